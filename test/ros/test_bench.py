"""A moment of every benchmark of `make bench`: they run and report numbers, never a speed."""

import json
import math
import shutil

from benchmarks import bench, common
from benchmarks import campaign as bench_campaign, closed_loop as bench_closed_loop
from benchmarks import envs as bench_envs, fleet as bench_fleet, kernel as bench_kernel
from benchmarks import rotors as bench_rotors, sensing as bench_sensing
import pytest


def positive(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def test_every_benchmark_runs_and_reports_the_issue_keys(tmp_path, ros_domain, capsys):
    out = tmp_path / 'bench.json'
    assert bench.main(['--smoke', '--domain', str(ros_domain), '--out', str(out)]) == 0
    report = json.loads(out.read_text())

    assert set(report['rk4_step_us']) == {'project', 'numpy_baseline', 'plain_float'}
    assert all(positive(v) for v in report['rk4_step_us'].values())
    # The step figures: the simulator's variants against the bare RK4 step.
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
    # Every target was evaluated, except batch N = 1e5 (not among the smoke sizes).
    absent = {'batch N=100000 project / numpy_naive'}
    own = {name for name, *_ in bench.TARGETS}
    assert [t['figure'] for t in report['targets'] if t['figure'] in own] == [
        name for name, *_ in bench.TARGETS if name not in absent]
    assert all(isinstance(t['met'], bool) for t in report['targets'])
    # The three single-body variants and the two batch variants compute the same numbers.
    assert report['raw']['rk4']['same_bits']
    assert all(row['same_bits'] for row in report['raw']['batch'])
    printed = capsys.readouterr().out
    assert 'rk4_step project' in printed
    # The lockstep closed loop, its DDS floor and their ratio, under the key of the target.
    cl = bench_closed_loop
    assert cl.RATIO_KEY == bench.CLOSED_LOOP_RATIO
    assert positive(report[cl.RATE_KEY])
    assert positive(report['floors'][cl.FLOOR_KEY])
    assert report['ratios'][cl.RATIO_KEY] == pytest.approx(
        report[cl.RATE_KEY] / report['floors'][cl.FLOOR_KEY], rel=1e-12)
    assert any(t['figure'] == cl.RATIO_KEY for t in report['targets'])

    # The kernel against both numpy baselines, the set-up's compile and each combination's
    # first call after it, the single body, the environments and the node's start-up with
    # and without the kernel.
    rows = report['kernel_ns_per_body_step']
    assert [row['N'] for row in rows] == list(bench_kernel.CONFIG['smoke']['sizes'])
    assert all(positive(row[k]) for row in rows
               for k in ('project', 'numpy_naive', 'numpy_inplace'))
    assert all(row['same_bits'] for row in report['raw']['kernel'])
    compile_s = report['kernel_compile_s']
    assert positive(compile_s['setup_compile_s']) and compile_s['signatures'] > 0
    assert positive(compile_s['ideal_cached_load_s'])
    assert set(compile_s['first_call_s']) == set(bench_kernel.CONFIG['smoke'][
        'compile_combinations'])
    assert all(positive(v) for v in compile_s['first_call_s'].values())
    assert positive(report['ratios'][bench_kernel.FIRST_USE_RATIO])
    assert all(positive(v) for v in report['single_body_us'].values())
    assert report['raw']['single_body']['same_bits']
    env = report['vector_env']
    assert all(positive(v) for v in env['step_us'].values())
    assert all(positive(v) for v in env['env_steps_per_s'].values())
    assert all(positive(v) for v in env['single_us'].values())
    # The fidelity models in the kernel and the environments (figures, no targets).
    rows = report['kernel_models_ns_per_body_step']
    assert [row['N'] for row in rows] == list(bench_kernel.CONFIG['smoke']['sizes'])
    assert all(positive(row[k]) for row in rows
               for k in ('ideal', 'tensor', 'lag', 'tensor_lag', 'ideal_attitude',
                         'tensor_lag_attitude'))
    models = report['vector_env_models']
    assert set(models['step_us']) == {'off', *bench_envs.ENV_MODELS}
    assert all(positive(v) for v in models['step_us'].values())
    assert set(models['single_us']) == {'off', 'all'}
    assert all(positive(v) for v in models['single_us'].values())
    startup = report['node_startup_s']
    assert positive(startup['installed']) and positive(startup['kernel_loaded'])
    assert math.isfinite(startup['growth_s'])
    assert set(report['single_body_switch']) == {'compiled_call_faster',
                                                 'startup_growth_below_0_5_s', 'switch'}
    for name, *_ in bench_kernel.TARGETS + bench_envs.TARGETS:
        if name in report['ratios']:
            assert positive(report['ratios'][name])
    evaluated = {t['figure'] for t in report['targets']}
    assert {'vector_env step / bare kernel', 'vector_env steps/s / numpy vector env',
            'AttitudeEnv make step / rk4_step_attitude'} <= evaluated
    assert 'single-body switch' in printed
    # The fleet: fleet_sim measured at the smoke sizes, beside one attitude_sim.
    fleet = report['fleet']
    assert [row['N'] for row in fleet['tried']] == list(bench_fleet.CONFIG['smoke']['sizes'])
    assert all(positive(row['real_time_factor']) and positive(row['rss_mb'])
               and positive(row['observer_received_per_s']) for row in fleet['tried'])
    assert positive(fleet['attitude_sim_rss_mb'])
    assert positive(report['ratios'][bench_fleet.RSS_RATIO])
    assert {bench_fleet.LARGEST, bench_fleet.RSS_RATIO} <= evaluated
    # The rotors' cost and the sensing CPU, each against its baseline of the same run.
    rotors = report['rotors']
    assert set(rotors['ratios']) == set(bench_rotors.TARGETS)
    assert all(positive(v) for v in rotors['ratios'].values())
    assert all(rotors['checks'].values())
    sensing = report['sensing']
    assert set(bench_sensing.RATIO_KEYS) <= set(sensing['ratios'])
    assert all(positive(v) for v in sensing['ratios'].values())
    assert set(bench_rotors.TARGETS) | set(bench_sensing.RATIO_KEYS) <= evaluated
    # The campaign's kernel against the bare attitude kernel, and 2 workers against 1.
    campaign = report['campaign']
    assert campaign['throughput']['n'] == bench_campaign.CONFIG['smoke']['n']
    assert all(positive(v) for v in campaign['throughput']['ns_per_body_step'].values())
    assert campaign['cluster']['runs'] == bench_campaign.CONFIG['smoke']['cluster']['runs']
    assert positive(campaign['cluster']['1_workers_s'])
    assert positive(campaign['cluster']['2_workers_s'])
    assert {name for name, *_ in bench_campaign.TARGETS} <= evaluated
    # The table prints each floor and each ratio.
    assert all(name in printed for name in report['floors'])
    assert all(name in printed for name in report['ratios'])


def test_free_run_count_comes_from_stamps_so_missed_messages_do_not_hide_steps():
    step = common.STEP_NS
    # Arrivals (wall ns, stamp ns): 3 messages reach the probe in (15, 100], but the stamps
    # say the node went from step 1 to step 10 meanwhile.
    arrivals = [(10, 1 * step), (20, 2 * step), (70, 7 * step), (100, 10 * step)]
    assert common.steps_between(arrivals, 15, 100) == (10 - 1, 3)


@pytest.mark.skipif(shutil.which('valgrind') is None,
                    reason='benchmarks.instructions needs valgrind')
def test_instructions_counts_one_call_of_this_tree():
    from benchmarks import instructions
    # One body's RK4 step in plain floats: some 2e4 instructions (the set-up, 1e9, cancels).
    one = instructions.per_call(instructions.ROOT, 'rk4_step:project', 1000)
    assert 5e3 < one < 1e5
