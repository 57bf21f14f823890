"""A moment of every benchmark of `make bench`: they run and report numbers, never a speed."""

import json
import math

from quad_attitude_sim.tools import bench


def positive(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def test_every_benchmark_runs_and_reports_the_issue_keys(tmp_path, ros_domain, capsys):
    out = tmp_path / 'bench.json'
    assert bench.main(['--smoke', '--domain', str(ros_domain), '--out', str(out)]) == 0
    report = json.loads(out.read_text())

    assert set(report['rk4_step_us']) == {'project', 'numpy_baseline', 'plain_float'}
    assert all(positive(v) for v in report['rk4_step_us'].values())
    # Issue 12's step figures: the simulator's variants against the bare RK4 step.
    assert set(report['simulator_step_us']) == {
        'rk4_step_attitude', 'ideal', 'lag', 'tensor', 'torque_free'}
    assert all(positive(v) for v in report['simulator_step_us'].values())
    for name in ('simulator_step / rk4_step_attitude', 'simulator_step lag / rk4_step_attitude',
                 'simulator_step tensor / rk4_step_attitude',
                 'simulator_step torque_free / rk4_step_attitude'):
        assert positive(report['ratios'][name])
    assert 'simulator_step / rk4_step_attitude' in [t['figure'] for t in report['targets']]
    # The ideal simulator's trajectory is the bare step's, and nothing saturated or clamped.
    assert report['raw']['step']['same_bits']
    assert not report['raw']['step']['saturated_or_clamped']
    sizes = [row['N'] for row in report['batch_ns_per_body_step']]
    assert sizes == list(bench.SMOKE['batch_sizes'])
    for row in report['batch_ns_per_body_step']:
        assert positive(row['project']) and positive(row['numpy_naive'])
    assert positive(report['node_free_run_steps_per_s'])
    assert positive(report['node_free_run_all_topics_subscribed_steps_per_s'])
    assert positive(report['node_realtime_cpu_percent'])
    for key in ('timer_jitter_ms', 'latency_ms'):
        assert set(report[key]) == {'p50', 'p99'}
        # A spacing can equal step_size to the nanosecond; a latency cannot be zero.
        assert all(math.isfinite(v) and v >= 0 for v in report[key].values())
    assert all(positive(v) for v in report['latency_ms'].values())
    # Every target of the issue was evaluated (batch N = 1e5 is not among the smoke sizes).
    assert len(report['targets']) == len(bench.TARGETS) - 1
    assert all(isinstance(t['met'], bool) for t in report['targets'])
    # The three single-body variants and the two batch variants compute the same numbers.
    assert report['raw']['rk4']['same_bits']
    assert all(row['same_bits'] for row in report['raw']['batch'])
    assert 'rk4_step project' in capsys.readouterr().out


def test_free_run_count_comes_from_stamps_so_missed_messages_do_not_hide_steps():
    step = bench.STEP_NS
    # Arrivals (wall ns, stamp ns): 3 messages reach the probe in (15, 100], but the stamps
    # say the node went from step 1 to step 10 meanwhile.
    arrivals = [(10, 1 * step), (20, 2 * step), (70, 7 * step), (100, 10 * step)]
    assert bench._steps_between(arrivals, 15, 100) == (10 - 1, 3)
