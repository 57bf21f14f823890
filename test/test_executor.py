"""The executor the executables spin in: rclpy 7.1.6's EventsExecutor, bounded spins only."""

from harness import installed_config, NodeProcess
from quad_attitude_sim.nodes import node_main
from quad_attitude_sim.tools import executor_repro


def test_events_executor_fires_timers_in_a_bounded_spin_and_never_in_an_unbounded_one():
    """
    The reproduction behind node_main.spin (see tools/executor_repro.py for the reason).

    If the unbounded spin starts firing timers, rclpy was fixed: the bounded loop in
    node_main.spin may then go, and this test with it.
    """
    bounded = executor_repro.run_case('spin_until_future_timeout', 'steady')
    # 80 ticks are due in the second; half allows for a loaded machine, the contrast is 0.
    assert bounded['ticks'] >= bounded['expected'] / 2, bounded
    for mode in ('spin', 'spin_once'):
        unbounded = executor_repro.run_case(mode, 'steady')
        assert unbounded['ticks'] == 0, (mode, unbounded)


def test_executables_spin_in_the_events_executor_by_default():
    assert node_main.executor_kind() == 'events'
    assert node_main.run.__defaults__[0] is node_main.spin


def test_an_unknown_executor_kind_ends_the_node_with_one_line(monkeypatch):
    monkeypatch.setenv(node_main.EXECUTOR_ENV, 'multi')
    code, output, seconds = NodeProcess('--params-file', installed_config()).finish()
    assert code == 1
    assert 'Traceback' not in output
    [line] = [x for x in output.splitlines() if 'cannot start' in x]
    assert node_main.EXECUTOR_ENV in line and 'events, single' in line, line
