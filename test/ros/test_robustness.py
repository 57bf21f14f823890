"""
Robustness: bad input, floods, long runs, signals and determinism.

Sized for CI; `make stress` sets QUAD_ATTITUDE_SIM_STRESS=1 for the long versions
(a 10 s flood, 1,000,000 free-run steps). Every case asserts what must hold and
prints its measured figure (run pytest with -s to see them).
"""

import math
import os
import signal
import subprocess
import sys
import time

import batch_steps
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from harness import installed_config, NodeProcess, Probe, spin_for, spin_until, stamp_ns
import numpy as np
import pytest
from quad_attitude_sim.physics import integrate, limits, rigid_body
from quad_attitude_sim.ros.qos import QOS
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

STRESS = os.environ.get('QUAD_ATTITUDE_SIM_STRESS') == '1'
FLOOD_S = 10.0 if STRESS else 2.0
LONG_RUN_STEPS = 1_000_000 if STRESS else 100_000
PEER = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'peer.py')
J = (0.002, 0.002, 0.004)
H = 0.0125
EPS = np.finfo(float).eps
MB = 1024 * 1024


def report(what, **figures):
    print(f'[robustness] {what}: ' + ', '.join(f'{k} = {v}' for k, v in figures.items()))


def omega_of(msg):
    return (msg.vector.x, msg.vector.y, msg.vector.z)


# Bad messages ------------------------------------------------------------------

BAD_TORQUES = [
    ((math.nan, 0.0, 0.0), ''), ((0.0, math.nan, 0.0), ''), ((0.0, 0.0, math.nan), ''),
    ((math.inf, 0.0, 0.0), ''), ((0.0, -math.inf, 0.0), ''), ((0.0, 0.0, math.inf), ''),
    ((0.01, 0.0, 0.0), 'odom'), ((0.01, 0.0, 0.0), 'base_link ' + 'x' * 10_000),
]
GOOD_TORQUES = [
    ((0.02, -0.01, 0.005), ''), ((1e308, -1e308, 0.0), 'base_link'),   # saturated to 0.1
    ((-0.0, 0.0, -0.0), ''), ((5e-324, -5e-324, 2.2250738585072014e-308), ''),
    ((0.0, 0.03, -0.02), 'base_link'),
]
BAD_DISTURBANCES = [
    ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0), ''), ((0.0, 0.0, 0.0), (math.inf, 0.0, 0.0), ''),
    ((0.0, -math.inf, 0.0), (0.0, 0.0, 0.0), ''), ((0.01, 0.0, 0.0), (0.0, 0.0, 0.0), 'map'),
]
GOOD_DISTURBANCES = [((0.004, 0.0, -0.001), (0.0, 0.0, 0.0), ''),
                     ((-0.0, 5e-324, 0.0), (1.0, 0.0, 0.0), 'base_link')]


def run_lockstep_sequence(rig, events):
    """Feed events in order, each one processed before the next; return published omegas."""
    sim, probe, ex = rig.sim, rig.probe, rig.executor
    for kind, payload in events:
        taken = sum(sim.counters.accepted.values()) + sum(sim.rejected.values())
        if kind == 'torque':
            (vector, frame) = payload
            probe.send_torque(*vector, frame_id=frame)
        else:
            (torque, force, frame) = payload
            probe.send_disturbance(torque, force, frame_id=frame)
        assert spin_until(ex, lambda: sum(sim.counters.accepted.values())
                          + sum(sim.rejected.values()) == taken + 1)
    assert spin_until(ex, lambda: len(probe.omega) == sim.simulator.step_count)
    return [omega_of(m) for m in probe.omega]


def test_bad_messages_are_rejected_counted_and_leave_the_trajectory_of_the_good_ones(rig):
    good, noisy = [], []
    for i, torque in enumerate(GOOD_TORQUES):
        step = [('disturbance', GOOD_DISTURBANCES[i % 2])] if i % 2 else []
        step.append(('torque', torque))
        good += step
        noisy += [('torque', b) for b in BAD_TORQUES] + \
            [('disturbance', b) for b in BAD_DISTURBANCES] + step
    burst = [('torque', BAD_TORQUES[i % len(BAD_TORQUES)]) for i in range(1000)]
    middle = len(noisy) // 2
    noisy = noisy[:middle] + burst + noisy[middle:]

    clean = rig('_clean', lockstep=True, initial_angular_velocity=[0.5, -1.0, 2.0])
    expected = run_lockstep_sequence(clean, good)
    dirty = rig('_dirty', lockstep=True, initial_angular_velocity=[0.5, -1.0, 2.0])
    started = time.monotonic()
    got = run_lockstep_sequence(dirty, noisy)
    bad = len(noisy) - len(good)
    assert sum(dirty.sim.rejected.values()) == bad
    assert dirty.sim.counters.accepted == clean.sim.counters.accepted
    assert got == expected and len(got) == len(GOOD_TORQUES)
    assert all(math.isfinite(c) for w in got for c in w)
    # The same trajectory from the core: bad input changed nothing.
    omega, core = (0.5, -1.0, 2.0), []
    disturbance = (0.0, 0.0, 0.0)
    for kind, payload in good:
        if kind == 'disturbance':
            disturbance = payload[0]
            continue
        applied = limits.clamp(payload[0], (0.1, 0.1, 0.1))
        total = tuple(a + d for a, d in zip(applied, disturbance))
        omega = limits.clamp(rigid_body.rk4_step(omega, J, total, H), (30.0,) * 3)
        core.append(omega)
    assert got == core
    report('bad messages', rejected=bad, accepted=len(good), seconds=round(
        time.monotonic() - started, 2), counts=dirty.sim.rejected)


# Bad parameters ---------------------------------------------------------------------

STARTUP_CASES = [
    ('inertia:=[0.0,0.002,0.004]', "'inertia'", 'finite and > 0'),
    ('inertia:=[-0.002,0.002,0.004]', "'inertia'", 'finite and > 0'),
    ('inertia:=[.nan,0.002,0.004]', "'inertia'", 'finite and > 0'),
    ('inertia:=[.inf,0.002,0.004]', "'inertia'", 'finite and > 0'),
    ('inertia:=[0.002,0.004]', "'inertia'", 'exactly 3 elements'),
    ('inertia:=[0.002,0.002,0.004,0.001]', "'inertia'", 'exactly 3 elements'),
    ('inertia:=[0.001,0.001,0.004]', "'inertia'", 'triangle inequality'),
    ('inertia:=heavy', "'inertia'", 'list of 3 doubles'),
    ('inertia:=[1,1,1]', "'inertia'", 'list of 3 doubles'),
    ('step_size:=1', "'step_size'", 'double (write 1.0, not 1)'),
    ('step_size:=0.0', "'step_size'", '> 0 and <= 0.1'),
    ('step_size:=-0.01', "'step_size'", 'Min: 0.0'),
    ('step_size:=0.5', "'step_size'", '<= 0.1'),
    ('max_torque:=[-0.1,0.1,0.1]', "'max_torque'", 'finite and >= 0'),
    ('max_angular_velocity:=[0.0,30.0,30.0]', "'max_angular_velocity'", 'finite and > 0'),
    ('command_timeout:=-1.0', "'command_timeout'", '>= 0'),
    ('publish_decimation:=0', "'publish_decimation'", 'Min: 1'),
    ('initial_orientation:=[0.0,0.0,0.0,0.0]', "'initial_orientation'", 'non-zero'),
]


def test_invalid_start_up_parameters_exit_non_zero_with_one_clear_line(tmp_path):
    yaml_case = tmp_path / 'integer.yaml'
    yaml_case.write_text('attitude_sim:\n  ros__parameters:\n    step_size: 1\n')
    cases = [(('--params-file', installed_config(), '-p', arg), name, rule)
             for arg, name, rule in STARTUP_CASES]
    cases.append((('--params-file', str(yaml_case)), "'step_size'", 'double'))
    # Started together: each is a whole Python process, and they are independent.
    running = [(NodeProcess(*args), name, rule) for args, name, rule in cases]
    for process, name, rule in running:
        code, output, seconds = process.finish(timeout=30)
        assert code != 0, output
        assert 'Traceback' not in output
        [line] = [x for x in output.splitlines() if 'cannot start' in x]
        assert name in line and rule in line, line
    report('start-up parameters', cases=len(cases), all_refused='yes')


RUNTIME_CASES = [
    ('inertia', [0.0, 0.002, 0.004]), ('inertia', [-0.002, 0.002, 0.004]),
    ('inertia', [math.nan, 0.002, 0.004]), ('inertia', [math.inf, 0.002, 0.004]),
    ('inertia', [0.002, 0.004]), ('inertia', [0.002, 0.002, 0.004, 0.001]),
    ('inertia', [0.001, 0.001, 0.004]), ('inertia', 'heavy'), ('inertia', [1, 1, 1]),
    ('step_size', 0.01), ('command_timeout', 1), ('max_torque', [-0.1, 0.1, 0.1]),
    ('max_angular_velocity', [0.0, 30.0, 30.0]), ('real_time_factor', -1.0),
    ('publish_decimation', 0), ('initial_orientation', [0.0, 0.0, 0.0, 0.0]),
    ('frame_id', ''), ('lockstep', False),
]


def plain(value):
    # Array parameters come back as array('d'); compare them as lists.
    return value if isinstance(value, (str, bool, int, float)) else list(value)


def test_invalid_runtime_parameters_are_refused_and_change_nothing(rig):
    commands = [(0.01 * k, -0.02, 0.005 * k) for k in range(1, 9)]
    clean = rig('_clean', lockstep=True)
    expected = run_lockstep_sequence(clean, [('torque', (c, '')) for c in commands])
    r = rig('_probe', lockstep=True)
    client = AsyncParameterClient(r.probe.node, 'attitude_sim')
    assert spin_until(r.executor, client.services_are_ready)
    before = r.sim.simulator.params
    declared = {name: r.sim.get_parameter(name).value for name, _ in RUNTIME_CASES}

    def set_and_check(parameters, atomic=False):
        future = (client.set_parameters_atomically if atomic else client.set_parameters)(
            parameters)
        assert spin_until(r.executor, future.done)
        response = future.result()
        results = [response.result] if atomic else response.results
        assert not any(x.successful for x in results), parameters
        assert all(x.reason for x in results)
        assert r.sim.simulator.params == before

    got = []
    for i, (name, value) in enumerate(RUNTIME_CASES):
        set_and_check([Parameter(name, value=value)])
        if i % 2 == 0 and len(got) < len(commands):
            got += run_lockstep_sequence(r, [('torque', (commands[len(got)], ''))])[len(got):]
    set_and_check([Parameter('max_torque', value=[0.01, 0.01, 0.01]),
                   Parameter('inertia', value=[1.0, 1.0, 3.0])], atomic=True)
    set_and_check([Parameter('command_timeout', value=2.0),
                   Parameter('step_size', value=0.02)], atomic=True)
    while len(got) < len(commands):
        got += run_lockstep_sequence(r, [('torque', (commands[len(got)], ''))])[len(got):]
    for name, value in declared.items():
        assert plain(r.sim.get_parameter(name).value) == plain(value), name
    assert got == expected
    report('runtime parameters', refused=len(RUNTIME_CASES) + 2, state_unchanged='yes')


# Processes over DDS ----------------------------------------------------------------

class Watcher:
    """A probe that keeps counts and the latest messages only: cheap at any rate."""

    def __init__(self, context, namespace):
        self.namespace = namespace
        self.probe = Probe(context, namespace, name='watcher', record=False)
        node = self.probe.node
        self.count = 0
        self.last = None
        self.samples = []          # (system time ns at arrival, stamp ns) while sampling
        self.sampling = False
        self.non_finite = 0
        self.status = None
        self.applied = None
        node.create_subscription(Vector3Stamped, 'angular_velocity', self._on_omega, QOS)
        node.create_subscription(Vector3Stamped, 'applied_torque', self._on_applied, QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)

    def _on_omega(self, msg):
        self.count += 1
        self.last = msg
        if not all(math.isfinite(c) for c in omega_of(msg)):
            self.non_finite += 1
        if self.sampling:
            self.samples.append((time.time_ns(), stamp_ns(msg)))

    def _on_applied(self, msg):
        self.applied = omega_of(msg)

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name.startswith(self.namespace + '/'):
                self.status = status

    def values(self):
        return {kv.key: kv.value for kv in self.status.values} if self.status else {}

    def spin_until(self, predicate, timeout_s=10.0):
        return spin_until(self.executor, predicate, timeout_s)

    def close(self):
        self.executor.shutdown()
        self.probe.node.destroy_node()


@pytest.fixture
def watcher(context, namespace):
    made = []

    def make(suffix=''):
        made.append(Watcher(context, namespace + suffix))
        return made[-1]
    yield make
    for w in made:
        w.close()


def settle_discovery(executor):
    # Discovery is asymmetric: our reader can know the node's writer before that writer
    # knows our reader, and a volatile writer sends only to readers it knows. In
    # lockstep every message is a step, so give the handshake time before the first.
    spin_for(executor, 0.5)


def start_node(namespace, *params):
    args = ['--params-file', installed_config()]
    for p in params:
        args += ['-p', p]
    return NodeProcess(*args, namespace=namespace)


def test_flood_keeps_steps_on_time_latest_command_wins_and_memory_flat(watcher, namespace):
    node = start_node(namespace, 'command_timeout:=0.0')
    w = watcher()
    try:
        assert w.spin_until(lambda: w.count > 40 and w.status is not None, 20)
        rss_before = node.rss_bytes()
        accepted_before = int(w.values()['accepted torque_cmd'])
        final = (0.0123, -0.0045, 0.006)
        flood = subprocess.Popen(
            [sys.executable, PEER, 'flood', namespace, str(FLOOD_S), *map(str, final)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        w.sampling = True
        assert w.spin_until(lambda: flood.poll() is not None, FLOOD_S + 30)
        out = flood.stdout.read()
        assert flood.returncode == 0, out
        published, seconds = out.split()[1], out.split()[3]
        rate = int(published) / float(seconds)
        assert w.spin_until(lambda: w.applied == final, 5), (w.applied, final)
        spin_for(w.executor, 1.2)   # one more diagnostics period, calm, still sampled
        w.sampling = False
        rss_after = node.rss_bytes()
        accepted = int(w.values()['accepted torque_cmd']) - accepted_before
    finally:
        code, output, _ = node.finish(signal.SIGINT)
    assert code == 0, output
    # Steps on time: from before the flood to the calm second after it, the node may fall
    # behind by at most 1 % of the wall time, i.e. its step count stays within 1 % of
    # wall / h (a stall within the flood is caught up; see the stall test below).
    fell_behind, window, steps = fell_behind_s(w.samples)
    assert abs(fell_behind) <= 0.01 * window, (fell_behind, window)
    assert float(w.values()['fell behind real time (s)']) == 0.0
    # The watcher shares 2 cores with the node and the flood: it may miss a few, not many.
    assert len(w.samples) >= 0.9 * (steps + 1)
    assert rss_after - rss_before < 10 * MB
    report('flood', published_per_s=round(rate),
           node_accepted_per_s=round(accepted / float(seconds)), window_s=round(window, 3),
           steps=steps, expected_steps=round(window / H, 1),
           fell_behind_ms=round(1e3 * fell_behind, 2),
           catch_up_limit_hits=w.values().get('catch-up limit hits'),
           rss_growth_MB=round((rss_after - rss_before) / MB, 2))


def fell_behind_s(samples, ends=20):
    """
    Return (how far the node fell behind real time, wall window, steps) over samples.

    Stamps are the node's ROS (system) time at start plus simulated time, so arrival
    time minus stamp is delivery latency plus how far the node is behind. Its smallest
    value over a few messages at each end filters out the latency (any one prompt
    delivery shows it).
    """
    arrival = np.array([a for a, _ in samples], dtype=np.int64)
    stamps = np.array([st for _, st in samples], dtype=np.int64)
    lag = (arrival - stamps) / 1e9
    window = (arrival[-1] - arrival[0]) / 1e9
    steps = round((stamps[-1] - stamps[0]) / 1e9 / H)
    return lag[-ends:].min() - lag[:ends].min(), window, steps


def stall(node, seconds):
    """Stop the node's process for seconds (SIGSTOP, SIGCONT); return the wall time."""
    started = time.monotonic()
    os.kill(node.pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(node.pid, signal.SIGCONT)
    return time.monotonic() - started


def test_a_stall_under_a_second_is_caught_up_and_a_longer_one_given_up_and_reported(
        watcher, namespace):
    # The pacing counts steps against wall time: the backlog of a stopped process is
    # caught up, 16 steps a tick, up to pacing.CATCH_UP_LIMIT_NS (1 s); past that the
    # backlog beyond one tick is given up, once, and diagnostics report it.
    node = start_node(namespace, 'command_timeout:=0.0')
    w = watcher()
    try:
        assert w.spin_until(lambda: w.count > 40 and w.status is not None, 20)
        w.sampling = True
        spin_for(w.executor, 0.5)
        short = stall(node, 0.5)
        spin_for(w.executor, 1.5)          # caught up, and a diagnostics period after it
        w.sampling = False
        caught_up = fell_behind_s(w.samples)[0]
        values = w.values()
        assert (values['catch-up limit hits'], values['fell behind real time (s)']) == (
            '0', '0.0'), values
        w.samples = []
        w.sampling = True
        spin_for(w.executor, 0.5)
        long = stall(node, 2.0)
        steps_then = w.count
        spin_for(w.executor, 1.5)
        assert w.spin_until(lambda: w.count > steps_then + 40 and int(
            w.values()['catch-up limit hits']) > 0, 5)
        spin_for(w.executor, 1.2)          # the next diagnostics, calm
        w.sampling = False
        gave_up = fell_behind_s(w.samples)[0]
        values = w.values()
        assert node.alive()
    finally:
        code, output, _ = node.finish(signal.SIGINT)
    assert code == 0, output
    # A step is 12.5 ms: the short stall is caught up to within one step.
    assert abs(caught_up) <= H, (caught_up, short)
    # The long one is given up once, all but the 16 steps of the tick that found it
    # (the process resumes a little after SIGCONT, hence the margin), and the reported
    # figure is what the stamps show.
    reported = float(values['fell behind real time (s)'])
    assert values['catch-up limit hits'] == '1', values
    assert long - 16 * H - H <= reported <= long + 0.25, (reported, long)
    assert reported == pytest.approx(gave_up, abs=2 * H), (reported, gave_up)
    report('stall', short_stall_s=round(short, 3), fell_behind_after_short_ms=round(
        1e3 * caught_up, 2), long_stall_s=round(long, 3), reported_given_up_s=reported,
        fell_behind_after_long_s=round(gave_up, 4))


def test_long_free_run_stays_finite_flat_in_memory_and_within_the_rk4_energy_bound(
        watcher, namespace):
    omega0, inertia = (1.0, -2.0, 0.5), (0.002, 0.003, 0.004)
    node = start_node(namespace, 'real_time_factor:=0.0', 'command_timeout:=0.0',
                      'initial_angular_velocity:=[1.0,-2.0,0.5]',
                      'inertia:=[0.002,0.003,0.004]')
    w = watcher()
    started = time.monotonic()
    try:
        assert w.spin_until(lambda: w.status is not None
                            and int(w.values()['steps']) >= 20_000, 60)
        rss_warm = node.rss_bytes()
        assert w.spin_until(lambda: int(w.values()['steps']) >= LONG_RUN_STEPS, 600)
        rss_end = node.rss_bytes()
        assert node.alive()
        values = w.values()
    finally:
        code, output, _ = node.finish(signal.SIGTERM)
    assert code == 0 and 'Traceback' not in output, output
    steps = int(values['steps'])
    drift = float(values['kinetic energy drift (relative)'])
    assert w.non_finite == 0 and all(math.isfinite(c) for c in omega_of(w.last))
    assert rss_end - rss_warm < 5 * MB
    # The node's trajectory is the core's, bit for bit; recompute the core's drift at the
    # diagnostics' step count and bound it: RK4's energy error after n steps is at most n
    # times the largest one-step energy error, estimated by step doubling (16/15 of the
    # difference between one step of h and two of h/2) over one period of the motion,
    # with a factor 2 for the estimate, plus rounding of n * 8 eps.
    _, final = integrate.simulate(omega0, inertia, (0.0, 0.0, 0.0), H, steps, record=False)
    energy0 = rigid_body.kinetic_energy(omega0, inertia)
    core_drift = abs(rigid_body.kinetic_energy(final, inertia) - energy0) / energy0
    assert drift == pytest.approx(core_drift, rel=1e-3, abs=1e-15)
    _, path = integrate.simulate(omega0, inertia, (0.0, 0.0, 0.0), H, 1000)
    one = np.array(batch_steps.rk4_step(path[:-1], inertia, np.zeros(3), H))
    half = batch_steps.rk4_step(path[:-1], inertia, np.zeros(3), H / 2)
    two = np.array(batch_steps.rk4_step(half, inertia, np.zeros(3), H / 2))
    energy = rigid_body.kinetic_energy
    local = np.abs(energy(one, inertia) - energy(two, inertia))
    bound = steps * (2 * 16 / 15 * local.max() / energy0 + 8 * EPS)
    assert drift <= bound
    report('long run', steps=steps, seconds=round(time.monotonic() - started, 1),
           steps_per_s=round(steps / (time.monotonic() - started)),
           rss_growth_MB=round((rss_end - rss_warm) / MB, 2), energy_drift=drift,
           rk4_bound=f'{bound:.3e}')


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM, signal.SIGINT, signal.SIGTERM])
def test_signal_during_free_run_ends_cleanly_within_2_s(watcher, namespace, signum):
    node = start_node(namespace, 'real_time_factor:=0.0')
    w = watcher()
    assert w.spin_until(lambda: w.count > 100, 20)
    code, output, seconds = node.finish(signum, timeout=10)
    assert code == 0, output
    assert 'Traceback' not in output
    assert seconds < 2.0
    report(f'signal {signal.Signals(signum).name} in free run', exit=code,
           seconds=round(seconds, 3))


def test_a_peer_killed_with_sigkill_does_not_disturb_the_node(watcher, namespace):
    node = start_node(namespace, 'command_timeout:=0.0')
    w = watcher()
    try:
        assert w.spin_until(lambda: w.count > 10, 20)
        peer = subprocess.Popen([sys.executable, PEER, 'peer', namespace],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert peer.stdout.readline().strip() == 'ready'
        assert w.spin_until(lambda: w.applied == (0.001, 0.0, 0.0), 5)
        peer.kill()
        peer.wait()
        # The probe did not spin while the peer died: up to QOS's depth (10) of the node's
        # messages wait for it, to arrive at once with older stamps. Sample after them.
        spin_for(w.executor, 0.2)
        w.sampling = True
        spin_for(w.executor, 1.5)
        w.probe.send_torque(0.0, 0.002, 0.0)
        assert w.spin_until(lambda: w.applied == (0.0, 0.002, 0.0), 5)
        w.sampling = False
        assert node.alive()
    finally:
        code, output, _ = node.finish(signal.SIGINT)
    assert code == 0, output
    arrivals = [s[0] for s in w.samples]
    stamps = [s[1] for s in w.samples]
    gaps = {b - a for a, b in zip(stamps, stamps[1:])}
    assert gaps == {12_500_000}, gaps   # every step published and received
    # ... and on time: the samples span the 1.5 s after the kill at 80 Hz, no stall.
    wall = (arrivals[-1] - arrivals[0]) / 1e9
    longest = max(b - a for a, b in zip(arrivals, arrivals[1:])) / 1e9
    assert wall >= 1.4 and longest < 0.1, (wall, longest)
    assert (stamps[-1] - stamps[0]) / 1e9 == pytest.approx(wall, rel=0.05)
    report('SIGKILLed peer', messages_after_kill=len(stamps), gaps_ns=sorted(gaps),
           wall_s=round(wall, 3), longest_arrival_gap_ms=round(1e3 * longest, 1))


def test_lockstep_runs_are_bit_identical_across_processes_and_restarts(watcher, namespace):
    commands = [(0.02 * math.sin(0.3 * k), 0.015 * math.cos(0.2 * k), -0.01) for k in range(60)]
    params = ('lockstep:=true', 'initial_angular_velocity:=[1.0,-2.0,0.5]')

    def drive(run):
        w = watcher(f'_{run}')
        node = start_node(w.namespace, *params)
        trajectory = []

        def record(msg):
            trajectory.append(omega_of(msg))
        recorder = w.probe.node.create_subscription(Vector3Stamped, 'angular_velocity', record,
                                                    QOS)
        try:
            assert w.spin_until(lambda: w.probe.torque_pub.get_subscription_count() > 0
                                and recorder.get_publisher_count() > 0, 20)
            settle_discovery(w.executor)
            for i, c in enumerate(commands):
                w.probe.send_torque(*c)
                assert w.spin_until(lambda: len(trajectory) == i + 1, 5), (run, i)
        finally:
            code, output, _ = node.finish(signal.SIGINT)
        assert code == 0, output
        return trajectory

    first, second, restarted = drive('a'), drive('b'), drive('a')
    assert first == second == restarted
    omega, core = (1.0, -2.0, 0.5), []
    for c in commands:
        omega = limits.clamp(rigid_body.rk4_step(omega, J, c, H), (30.0,) * 3)
        core.append(omega)
    assert first == core
    report('determinism', runs=3, steps=len(first), identical='bit for bit')


def test_divergence_is_held_reported_as_error_and_logged_once(watcher, namespace):
    node = start_node(namespace, 'max_torque:=[1e300,1e300,1e300]',
                      'max_angular_velocity:=[1e300,1e300,1e300]', 'command_timeout:=0.0',
                      'inertia:=[0.002,0.003,0.004]', 'initial_angular_velocity:=[1.0,2.0,3.0]')
    w = watcher()
    try:
        assert w.spin_until(lambda: w.count > 5 and w.status is not None, 20)
        w.probe.send_torque(1e3, 1e3, 1e3)
        assert w.spin_until(lambda: w.status is not None and w.status.level == w.status.ERROR,
                            5)
        held = omega_of(w.last)
        count = w.count
        spin_for(w.executor, 0.5)
        assert w.count > count and omega_of(w.last) == held   # still publishing, held
        client = w.probe.node.create_client(Trigger, f'{namespace}/attitude_sim/reset')
        assert w.spin_until(client.service_is_ready, 5)
        future = client.call_async(Trigger.Request())
        assert w.spin_until(future.done, 5) and future.result().success
        w.probe.send_torque(0.0, 0.0, 0.0)
        assert w.spin_until(lambda: omega_of(w.last) != held, 5)
    finally:
        code, output, _ = node.finish(signal.SIGINT)
    assert code == 0, output
    assert w.non_finite == 0
    assert output.count('state went non-finite') == 1, output
    report('divergence', non_finite_published=w.non_finite, error_logs=1,
           held_omega=held)
