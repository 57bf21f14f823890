"""
RotorPy's BatchedMultirotor step, timed per body-step; run in a venv of its own by peers.py.

Prints one JSON line: ns per body-step (median of the repeats) for N Crazyflies stepped
together by ``BatchedMultirotor.step`` (PyTorch on the CPU, float64, its fixed-step
``rk4`` integrator, aerodynamics off, ``cmd_motor_speeds`` control) at 100 Hz. Run with
one torch thread. Arguments: N, steps, repeats.
"""

import json
import statistics
import sys
import time


def main(argv):
    """Time RotorPy's batched step over N vehicles and print the figure as JSON."""
    import torch
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams
    n, steps, repeats = (int(a) for a in argv[:3])
    torch.set_num_threads(1)
    device = torch.device('cpu')
    params = BatchedMultirotorParams([quad_params] * n, n, device)
    hover = 1000.0
    zeros = torch.zeros(n, 3, dtype=torch.double)
    state = {'x': zeros.clone(), 'v': zeros.clone(),
             'q': torch.tensor([[0.0, 0.0, 0.0, 1.0]] * n, dtype=torch.double),
             'w': zeros.clone(), 'wind': zeros.clone(),
             'rotor_speeds': torch.full((n, 4), hover, dtype=torch.double)}
    vehicle = BatchedMultirotor(params, n, state, device, control_abstraction='cmd_motor_speeds',
                                aero=False, integrator='rk4')
    control = {'cmd_motor_speeds': torch.full((n, 4), hover, dtype=torch.double)}
    dt = 0.01
    idxs = torch.arange(n)  # a tensor: a list of N ints is converted again at every step

    def run(state):
        for _ in range(steps):
            state = vehicle.step(state, control, dt, idxs)
        return state

    state = run(state)
    figures = []
    for _ in range(repeats):
        start = time.perf_counter()
        state = run(state)
        figures.append((time.perf_counter() - start) / (n * steps) * 1e9)
    print(json.dumps({'peer': 'rotorpy', 'ns_per_body_step': statistics.median(figures),
                      'all': figures, 'n': n, 'steps_per_call': 1,
                      'model': 'BatchedMultirotor, torch CPU float64, rk4 at 100 Hz, aero off'}))


if __name__ == '__main__':
    main(sys.argv[1:])
