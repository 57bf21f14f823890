"""The executors the executables spin in: rclpy's SingleThreadedExecutor, or its EventsExecutor."""

import signal

from benchmarks import executor_repro
from harness import installed_config, NodeProcess, Probe, spin_until
from quad_attitude_sim.ros import node_main


def test_events_executor_fires_timers_in_a_bounded_spin_and_never_in_an_unbounded_one():
    """
    The reproduction behind node_main.spin (see benchmarks/executor_repro.py for the reason).

    If the unbounded spin starts firing timers, rclpy was fixed: the bounded loop in
    node_main.spin may then go, and this test with it.
    """
    bounded = executor_repro.run_case('spin_until_future_timeout', 'steady')
    # 80 ticks are due in the second; half allows for a loaded machine, the contrast is 0.
    assert bounded['ticks'] >= bounded['expected'] / 2, bounded
    for mode in ('spin', 'spin_once'):
        unbounded = executor_repro.run_case(mode, 'steady')
        assert unbounded['ticks'] == 0, (mode, unbounded)


def test_executables_spin_through_node_main_in_the_single_threaded_executor_by_default(
        monkeypatch):
    monkeypatch.delenv(node_main.EXECUTOR_ENV, raising=False)
    assert node_main.executor_kind() == 'single'
    assert node_main.run.__defaults__[0] is node_main.spin


def test_the_events_executor_runs_the_installed_node_at_its_rate_and_ends_cleanly(
        context, namespace, monkeypatch):
    from rclpy.executors import SingleThreadedExecutor
    monkeypatch.setenv(node_main.EXECUTOR_ENV, 'events')
    node = NodeProcess('--params-file', installed_config(), namespace=namespace)
    probe = Probe(context, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    try:
        assert spin_until(executor, probe.connected, timeout_s=20), node.output()
        probe.send_torque(0.05, 0.0, 0.0)
        assert spin_until(executor, lambda: probe.omega[-1].vector.x > 0.0, timeout_s=5)
        # Half a second of steps more: the step timer fires under the EventsExecutor.
        count = len(probe.omega)
        assert spin_until(executor, lambda: len(probe.omega) >= count + 40, timeout_s=5)
    finally:
        code, output, _ = node.finish(signal.SIGINT)
        executor.shutdown()
        probe.node.destroy_node()
    assert code == 0, output
    assert 'Traceback' not in output


def test_an_unknown_executor_kind_ends_the_node_with_one_line(monkeypatch):
    monkeypatch.setenv(node_main.EXECUTOR_ENV, 'multi')
    code, output, seconds = NodeProcess('--params-file', installed_config()).finish()
    assert code == 1
    assert 'Traceback' not in output
    [line] = [x for x in output.splitlines() if 'cannot start' in x]
    assert node_main.EXECUTOR_ENV in line and 'single, events' in line, line
