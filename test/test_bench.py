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
    sizes = [row['N'] for row in report['batch_ns_per_body_step']]
    assert sizes == list(bench.SMOKE['batch_sizes'])
    for row in report['batch_ns_per_body_step']:
        assert positive(row['project']) and positive(row['numpy_naive'])
    assert positive(report['node_free_run_steps_per_s'])
    assert positive(report['node_free_run_all_topics_subscribed_steps_per_s'])
    assert positive(report['node_realtime_cpu_percent'])
    for run in (report, report['node_realtime_1khz']):
        for key in ('timer_jitter_ms', 'latency_ms'):
            assert set(run[key]) == {'p50', 'p99'}
            # A spacing can equal step_size to the nanosecond; a latency cannot be zero.
            assert all(math.isfinite(v) and v >= 0 for v in run[key].values())
        assert all(positive(v) for v in run['latency_ms'].values())
    assert positive(report['node_realtime_1khz']['cpu_percent'])

    # Every floor measured beside the node, and every ratio to one, is a finite number.
    assert {'publish_1_topic_iterations_per_s', 'publish_5_topics_iterations_per_s',
            'timer_80hz_cpu_percent', 'timer_1khz_cpu_percent',
            'timer_80hz_single_threaded_cpu_percent', 'publish_1_topic_80hz_cpu_percent',
            } <= set(report['floors'])
    assert all(positive(v) for v in report['floors'].values()), report['floors']
    for key in (bench.FREE_RUN_RATIO, bench.FREE_RUN_ALL_RATIO, bench.CPU_RATIO,
                bench.CPU_1KHZ_RATIO):
        assert positive(report['ratios'][key]), key
    assert all(positive(v) for v in report['ratios'].values()), report['ratios']
    # Every target was evaluated, except batch N = 1e5 (not among the smoke sizes) and the
    # closed loop's when its benchmark is not registered.
    absent = {'batch N=100000 project / numpy_naive'} | (
        set() if bench.CLOSED_LOOP_RATIO in report['ratios'] else {bench.CLOSED_LOOP_RATIO})
    assert [t['figure'] for t in report['targets']] == [
        name for name, *_ in bench.TARGETS if name not in absent]
    assert all(isinstance(t['met'], bool) for t in report['targets'])
    # The three single-body variants and the two batch variants compute the same numbers.
    assert report['raw']['rk4']['same_bits']
    assert all(row['same_bits'] for row in report['raw']['batch'])
    printed = capsys.readouterr().out
    assert 'rk4_step project' in printed
    # The table prints each floor and each ratio.
    assert all(name in printed for name in report['floors'])
    assert all(name in printed for name in report['ratios'])


def test_free_run_count_comes_from_stamps_so_missed_messages_do_not_hide_steps():
    step = bench.STEP_NS
    # Arrivals (wall ns, stamp ns): 3 messages reach the probe in (15, 100], but the stamps
    # say the node went from step 1 to step 10 meanwhile.
    arrivals = [(10, 1 * step), (20, 2 * step), (70, 7 * step), (100, 10 * step)]
    assert bench._steps_between(arrivals, 15, 100) == (10 - 1, 3)
