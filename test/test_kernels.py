"""The compiled batch kernel: bit for bit N single-body runs, and loaded only where needed."""

import math
import os
import signal
import subprocess
import sys

from harness import installed_config, NodeProcess, Probe, spin_until
import numpy as np
import pytest
from quad_attitude_sim.core import dynamics
from rclpy.executors import SingleThreadedExecutor

STUDY_J = (0.002, 0.002, 0.004)
H = 0.0125


def bodies(n, seed):
    """Return random omega (rad/s), per-body inertia (kg m^2), torque (N m), quaternions."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(-35.0, 35.0, (n, 3))
    # Per-body inertia, every one a rigid body (each J_i below the sum of the other two).
    inertia = rng.uniform(0.001, 0.004, (n, 3))
    inertia[:, 2] = np.minimum(inertia[:, 2], 0.99 * (inertia[:, 0] + inertia[:, 1]))
    torque = rng.uniform(-0.1, 0.1, (n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return omega, inertia, torque, q


def single_run(omega, inertia, torque, steps, limit, q=None):
    """Step one body on the plain-float path: omega (and q) after every step."""
    w, trail = tuple(omega), [tuple(omega)]
    for _ in range(steps):
        if q is None:
            w = dynamics.rk4_step(w, tuple(inertia), tuple(torque), H)
        else:
            w, q = dynamics.rk4_step_attitude(w, q, tuple(inertia), tuple(torque), H)
        w = dynamics.clamp(w, limit)
        trail.append(w)
    return np.array(trail), q


def test_zero_order_hold_with_clamp_and_per_body_inertia_across_chunks():
    # Three chunks, the last a short one; the clamp acts (rates start beyond 30 rad/s) and
    # every body has its own inertia and torque.
    n = 2 * dynamics._CHUNK + 7
    omega, inertia, torque, _ = bodies(n, 1)
    limit = (30.0, 25.0, 30.0)
    _, trail = dynamics.simulate(omega, inertia, torque, H, 9, max_angular_velocity=limit)
    _, last = dynamics.simulate(omega, inertia, torque, H, 9, max_angular_velocity=limit,
                                record=False)
    assert np.array_equal(last, trail[-1])
    clamped = 0
    for i in (0, 1, dynamics._CHUNK - 1, dynamics._CHUNK, 2 * dynamics._CHUNK, n - 1,
              *range(3, n, 4099)):
        single, _ = single_run(omega[i], inertia[i], torque[i], 9, limit)
        assert np.array_equal(trail[:, i], single), i
        clamped += np.any(np.abs(single) == np.array(limit))
    assert clamped > 0


def test_no_clamp_is_the_unclamped_arithmetic_even_for_huge_rates():
    omega, inertia, torque, _ = bodies(64, 2)
    omega *= 1e3
    with np.errstate(all='ignore'):
        _, trail = dynamics.simulate(omega, inertia, torque, H, 5)
        for i in range(64):
            single = [tuple(omega[i])]
            for _ in range(5):
                single.append(dynamics.rk4_step(single[-1], tuple(inertia[i]),
                                                tuple(torque[i]), H))
            assert np.array_equal(trail[:, i], np.array(single), equal_nan=True)
    assert np.any(np.isnan(trail[-1])) and np.any(np.abs(trail[1]) > 30.0)


def test_time_varying_torque_at_stage_times_equals_single_runs():
    n = 50
    omega, inertia, _, _ = bodies(n, 3)
    phase = np.linspace(0.0, math.pi, n)[:, None] * np.array([1.0, 2.0, 3.0])

    def torque(t):
        return 0.05 * np.sin(7.0 * t + phase)

    limit = (30.0, 30.0, 30.0)
    _, trail = dynamics.simulate(omega, inertia, torque, 0.01, 40, max_angular_velocity=limit,
                                 t0=0.3)
    for i in range(0, n, 7):
        _, single = dynamics.simulate(omega[i], inertia[i], lambda t, i=i: torque(t)[i], 0.01,
                                      40, max_angular_velocity=limit, t0=0.3)
        assert np.array_equal(trail[:, i], single)
    # The one-step form: torque_of_t returning (N, 3).
    step = dynamics.rk4_step_timed(omega, inertia, torque, 0.3, 0.01)
    for i in (0, n - 1):
        assert tuple(step[i]) == dynamics.rk4_step_timed(
            tuple(omega[i]), tuple(inertia[i]), lambda t, i=i: torque(t)[i], 0.3, 0.01)


def test_batch_attitude_step_equals_the_single_body_attitude_step():
    n = 3000
    omega, inertia, torque, q = bodies(n, 4)
    new_omega, new_q = dynamics.rk4_step_attitude(omega, q, inertia, torque, H)
    assert new_omega.shape == (n, 3) and new_q.shape == (n, 4)
    for i in range(0, n, 37):
        w, qi = dynamics.rk4_step_attitude(tuple(omega[i]), tuple(q[i]), tuple(inertia[i]),
                                           tuple(torque[i]), H)
        assert tuple(new_omega[i]) == w and tuple(new_q[i]) == qi
    # Shared (3,) inertia and torque broadcast; one quaternion for all.
    shared_omega, shared_q = dynamics.rk4_step_attitude(omega, q[0], STUDY_J, torque[0], H)
    w, qi = dynamics.rk4_step_attitude(tuple(omega[5]), tuple(q[0]), STUDY_J,
                                       tuple(torque[0]), H)
    assert tuple(shared_omega[5]) == w and tuple(shared_q[5]) == qi


def test_kernel_attitude_over_many_steps_with_clamp_equals_the_simulator_arithmetic():
    from quad_attitude_sim.core import kernels
    n = 700
    omega, inertia, torque, q = bodies(n, 5)
    limit = (30.0, 30.0, 30.0)
    rows = [np.ascontiguousarray(a.T) for a in (omega, q, inertia, torque)]
    w, qr, j, tau = rows
    record = np.empty((13, n, 3))
    record[0] = omega
    kernels.rk4_rows(w, qr, j, tau, tau, tau, H, 12, np.array(limit), record)
    for i in range(0, n, 23):
        single, qi = single_run(omega[i], inertia[i], torque[i], 12, limit, tuple(q[i]))
        assert np.array_equal(record[:, i], single)
        assert tuple(qr[:, i]) == qi


def test_renormalisation_is_math_hypot_bit_for_bit_at_every_scale():
    from quad_attitude_sim.core import kernels
    rng = np.random.default_rng(6)
    q = rng.normal(size=(20000, 4)) * np.exp(rng.uniform(-4, 4, (20000, 1)))
    q[:500] *= 1e-310           # all subnormal
    q[500:1000] *= 1e300        # near overflow
    q[1000:1500, :3] *= 1e-170  # some components' squares underflow
    q[1500:1510] = [0.0, 0.0, 0.0, 0.0]
    q[1510:1520, 2] = np.nan
    q[1520:1530, 0] = -np.inf
    rows = np.ascontiguousarray(q.T)
    kernels.normalize_rows(rows)
    for i in range(len(q)):
        expected = dynamics.normalize_quaternion(tuple(q[i]))
        got = tuple(rows[:, i])
        assert got == expected or (all(map(math.isnan, got))
                                   and all(map(math.isnan, expected))), (i, q[i])


def test_a_diverging_body_stays_visible_and_leaves_the_others_alone():
    omega = np.array([[1e200, 1e200, 0.0], [1.0, -2.0, 0.5]])
    inertia = (0.002, 0.003, 0.004)
    _, last = dynamics.simulate(omega, inertia, (0.0, 0.0, 0.0), H, 3, record=False)
    assert not np.all(np.isfinite(last[0]))
    _, single = dynamics.simulate(omega[1], inertia, (0.0, 0.0, 0.0), H, 3)
    assert np.array_equal(last[1], single[-1])


def _modules_after(code):
    out = subprocess.run([sys.executable, '-c', code + '\nimport sys\nprint(sorted(m for m in '
                          'sys.modules if m.split(".")[0] in ("numba", "llvmlite", '
                          '"gymnasium")))'], capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_importing_dynamics_and_stepping_one_body_never_loads_numba():
    assert _modules_after(
        'from quad_attitude_sim.core import dynamics, simulator, params\n'
        'dynamics.rk4_step((1.0, 2.0, 3.0), (0.002, 0.002, 0.004), (0.0, 0.0, 0.0), 0.01)\n'
        'dynamics.simulate((1.0, 2.0, 3.0), (0.002, 0.002, 0.004), (0.1, 0.0, 0.0), 0.01, 5)\n'
        'simulator.Simulator(params.defaults()).step()') == '[]'
    # A batch call is what loads it (so the check above can fail).
    assert "'numba'" in _modules_after(
        'import numpy as np\nfrom quad_attitude_sim.core import dynamics\n'
        'dynamics.rk4_step(np.zeros((2, 3)), (0.002, 0.002, 0.004), (0.0, 0.0, 0.0), 0.01)')


def test_a_second_process_loads_the_kernels_from_the_cache():
    code = ('from quad_attitude_sim.core import kernels\nkernels.compile_all()\n'
            's = kernels.rk4_rows.stats\n'
            'print(sum(s.cache_hits.values()), sum(s.cache_misses.values()), kernels.cache_dir())')
    run = [sys.executable, '-c', code]
    subprocess.run(run, check=True, capture_output=True)   # compiles if needed
    hits, misses, directory = subprocess.run(run, check=True, capture_output=True,
                                             text=True).stdout.split()
    assert (int(hits), int(misses)) == (1, 0)
    assert any(name.startswith('kernels.rk4_rows') and name.endswith('.nbi')
               for name in os.listdir(directory))


def test_the_installed_node_never_imports_numba_or_gymnasium(context, namespace, monkeypatch):
    # The interpreter lists every module it imports (-X importtime, through the environment
    # for the installed script) on stderr, which NodeProcess keeps with stdout.
    monkeypatch.setenv('PYTHONPROFILEIMPORTTIME', '1')
    node = NodeProcess('--params-file', installed_config(), namespace=namespace)
    monkeypatch.delenv('PYTHONPROFILEIMPORTTIME')
    probe = Probe(context, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    try:
        assert spin_until(executor, probe.connected, timeout_s=20), 'no output from the node'
        probe.send_torque(0.05, 0.0, 0.0)
        assert spin_until(executor, lambda: sum(m.vector.x > 0.0 for m in probe.omega) > 5,
                          timeout_s=5)
    finally:
        code, output, _ = node.finish(signal.SIGINT)
        executor.shutdown()
        probe.node.destroy_node()
    assert code == 0, output
    imported = [line.split('|')[-1].strip() for line in output.splitlines()
                if line.startswith('import time:')]
    # The listing holds what the node's modules import (the entry point's own module is
    # loaded by importlib.import_module, which the listing leaves out).
    assert 'quad_attitude_sim.core.simulator' in imported and 'numpy' in imported
    watched = ('numba', 'llvmlite', 'gymnasium', 'quad_attitude_sim')
    loaded = sorted(m for m in imported if m.split('.')[0] in watched)
    assert not [m for m in loaded if m.split('.')[0] != 'quad_attitude_sim'], loaded
    assert 'quad_attitude_sim.core.kernels' not in loaded
    assert not any(m.startswith('quad_attitude_sim.envs') for m in loaded)


@pytest.mark.parametrize('shape', [(2, 5, 3), (1, 3)])
def test_batch_step_keeps_any_leading_shape(shape):
    rng = np.random.default_rng(8)
    omega = rng.uniform(-5, 5, shape)
    step = dynamics.rk4_step(omega, STUDY_J, (0.01, 0.0, -0.01), H)
    assert step.shape == shape
    flat = omega.reshape(-1, 3)
    assert tuple(step.reshape(-1, 3)[-1]) == dynamics.rk4_step(tuple(flat[-1]), STUDY_J,
                                                               (0.01, 0.0, -0.01), H)


def test_checked_entry_point_runs_the_kernel_and_refuses_a_wrong_layout():
    from quad_attitude_sim.core import kernels
    omega, inertia, torque, q = bodies(10, 9)
    w, j, t, qr = (np.ascontiguousarray(a.T) for a in (omega, inertia, torque, q))
    record = np.empty((4, 10, 3))
    record[0] = omega
    kernels.rk4(w, j, t, H, steps=3, orientation=qr, limit=(30.0, 30.0, 30.0), record=record)
    single, qi = single_run(omega[4], inertia[4], torque[4], 3, (30.0, 30.0, 30.0), tuple(q[4]))
    assert np.array_equal(record[:, 4], single) and tuple(qr[:, 4]) == qi
    with pytest.raises(ValueError, match=r'inertia must have shape \(3, 10\)'):
        kernels.rk4(w, j[:, :9].copy(), t, H)
    with pytest.raises(ValueError, match='torque_start must be C-contiguous'):
        kernels.rk4(w, j, np.asfortranarray(np.ones((3, 10))), H)
    with pytest.raises(ValueError, match='orientation must have shape'):
        kernels.rk4(w, j, t, H, orientation=np.zeros((3, 10)))
    with pytest.raises(ValueError, match='record must be'):
        kernels.rk4(w, j, t, H, steps=2, record=np.empty((2, 10, 3)))
    with pytest.raises(ValueError, match='omega must be a 2-D'):
        kernels.rk4(omega[0], j, t, H)
