"""
The Monte Carlo campaign's benchmarks, as ratios against baselines measured in the same run.

:func:`run` returns the figures (``make bench BENCH_ARGS='--only campaign'``, or alone
``python -m benchmarks.campaign [--smoke] [--million] [--controllers]``, which prints
them as JSON; ``--million`` adds the campaign of 1e6 runs, too long for ``make bench``;
``--controllers`` gives the controllers' figures alone):

* ``throughput``: body-steps per second of one block of N = 1e5 closed-loop runs
  (:func:`..campaign.runs.evaluate`: sampling, the host's set-up and the compiled loop of
  controller and plant, figures included) against the bare ideal-plant attitude kernel
  (:func:`..physics.compiled.rk4_rows`, omega and quaternion) on N = 1e5 bodies for as
  many steps, both single-threaded in this process, repeats interleaved (the best of
  each). The target case samples the ideal plant's inertia, the gains, the setpoint
  step and a gust; ``models`` adds the full tensor, the actuator lag, gyro noise and
  turbulence (reported, no target); ``kernel_only`` is the compiled loop alone.
* ``controllers``: body-steps per second of one block of N = 4096 runs of the target
  case flown by a controller of the user's, against the reference cascade's, repeats
  interleaved: ``python`` (``examples/numpy_cascade.py``, numpy between compiled plant
  steps), ``compiled`` (``examples/compiled_cascade.py``, the cascade as a fused law)
  and ``geometric`` (``examples/geometric_law.py``), and ``policy``, an MLP of 64 x 64
  (tanh) in onnxruntime on the CPU, a PD law in its weights (both reported, no target),
  each printed as its ratio to the reference; the compiled kinds and the reference are
  timed 3 times as often as the others (their blocks are short).
* ``rotors``: body-steps per second of one block of N = 4096 runs of the target case
  with the rotors (``vehicle.actuation: motors``, the seed's body as the ``seed`` preset)
  and a motor fault at a sampled time, against the target case, alternated runs.
* ``estimator``: body-steps per second of one block of N = 4096 runs of the target case
  with the estimator (its defaults: config/imu_adis16448.yaml's accelerometer and
  magnetometer noise) and that file's gyro noise, against the reference campaign with
  the same gyro noise (the controller on the true attitude), and the ideal plant's
  (no noise) beside them; repeats interleaved.
* ``cluster``: one campaign on a local Dask cluster of 1 worker process and of 2,
  each cluster started and warmed before the clock starts; the ratio of their times.
* ``million``: the installed ``study campaign`` of 1e6 runs of 4 s in a subprocess on 2
  workers: wall time, runs per second, and the peak memory of the process tree (sampled
  every 0.5 s).

Each figure carries the machine's load average at its start: the 2 cores are shared.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import psutil
from quad_attitude_sim.ros.testing import executable

from .common import interleaved

__all__ = ['CONFIG', 'TARGETS', 'estimator', 'run', 'table_lines']

# Targets: (figure, relation, limit, what it says), as the runner's.
TARGETS = (
    ('throughput closed / bare', '>=', 0.3, '>= 0.3 x the bare attitude kernel'),
    ('cluster 2 / 1 workers', '>=', 1.6, '>= 1.6 x one worker'),
    ('python controller / reference', '>=', 0.2, '>= 0.2 x the compiled reference'),
    ('compiled law / reference', '>=', 0.8, '>= 0.8 x the compiled reference'),
    ('rotors / reference', '>=', 0.33, '>= 0.33 x the reference campaign'),
    ('estimator / reference', '>=', 0.25, '>= 0.25 x the reference with the same noise'),
)

IDEAL = {
    'campaign': {'runs': 100_000, 'duration': 4.0, 'seed': 1, 'block': 100_000},
    'inertia': {'scale': {'uniform': [0.8, 1.2]}, 'jx': {'uniform': [0.0019, 0.0021]},
                'jy': {'uniform': [0.0019, 0.0021]}, 'ratio': {'uniform': [0.9, 1.0]}},
    'disturbance': {'profile': 'gust', 'torque': [{'uniform': [-0.03, 0.03]}, 0.02, 0.0],
                    'start': {'uniform': [0.2, 0.8]}, 'duration': 0.1},
    'setpoint': {'time': 1.5, 'roll': {'uniform': [-0.6, 0.6]},
                 'pitch': {'uniform': [-0.6, 0.6]}, 'yaw': {'uniform': [-0.3, 0.3]}},
    'gains': {'rate_gain': [{'uniform': [0.056, 0.084]}, {'uniform': [0.056, 0.084]}, 0.14]},
    'pass': {'settling_time': 1.0, 'peak_error': 0.1},
}
MODELS = dict(
    IDEAL,
    inertia=dict(IDEAL['inertia'], ratio={'uniform': [0.9, 0.97]},
                 products=[{'uniform': [-2e-5, 2e-5]}, 0.0, 0.0]),
    actuator_time_constant={'uniform': [0.00625, 0.03]},
    gyro={'noise_density': {'uniform': [0.0, 2e-4]}, 'bias_random_walk': 3.88e-5},
    disturbance={'profile': 'turbulence', 'sigma': [{'uniform': [0.0, 0.01]}, 0.005, 0.0]})
CONFIG = {'full': {'n': 100_000, 'repeats': 5, 'controllers': {'n': 4096, 'repeats': 3},
                   'cluster': {'runs': 131_072, 'block': 16_384, 'repeats': 3},
                   'rotors': {'n': 4096, 'repeats': 5}, 'estimator': {'n': 4096, 'repeats': 3}},
          'smoke': {'n': 2_000, 'repeats': 1, 'controllers': {'n': 256, 'repeats': 1},
                    'cluster': {'runs': 2_000, 'block': 500, 'repeats': 1},
                    'rotors': {'n': 256, 'repeats': 1}, 'estimator': {'n': 256, 'repeats': 1}}}
# The target case with the rotors (the seed's body, step and gains as a motors preset) and
# a motor losing efficiency at a sampled time: rotors() against the target case.
ROTORS = dict(IDEAL, vehicle={'actuation': 'motors', 'preset': 'seed'},
              faults={'motor_efficiency': {'uniform': [0.8, 1.0]},
                      'motor': {'choice': [1, 2, 3, 4]}, 'time': {'uniform': [0.0, 4.0]}})
# The controllers of the user's that controllers() flies, as controller sections.
FLOWN = {
    'python': {'kind': 'python', 'target': 'examples.numpy_cascade:NumpyCascade'},
    'compiled': {'kind': 'compiled', 'target': 'examples.compiled_cascade:law'},
    'geometric': {'kind': 'compiled', 'target': 'examples.geometric_law:law',
                  'parameters': {'k_R': [0.6, 0.6, 0.5], 'k_omega': [0.06, 0.06, 0.1]}},
}

# The kinds whose blocks are compiled through: timed 3 times as often (controllers()).
FAST = ('reference', 'compiled', 'geometric')


def _load():
    return round(os.getloadavg()[0], 2)


def _bare(n, steps):
    """Return a function running the bare attitude kernel on n bodies for steps steps."""
    from quad_attitude_sim.physics import compiled
    rng = np.random.default_rng(0)
    omega = rng.normal(0.0, 0.5, (3, n))
    q = np.zeros((4, n))
    q[3] = 1.0
    inertia = np.ascontiguousarray(np.broadcast_to(np.array([[0.002], [0.002], [0.004]]),
                                                   (3, n)))
    torque = rng.normal(0.0, 0.01, (3, n))
    limit = np.full(3, 30.0)
    record = np.empty((0, n, 3))

    def run():
        compiled.rk4_rows((omega, inertia, q, limit), (torque, torque, torque), 0.0125, steps,
                          record)
    return run


def _copied(value):
    """Return a copy of value's arrays: an array, a record of arrays (a namedtuple), or value."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple) and hasattr(value, '_fields'):
        return type(value)(*map(_copied, value))
    return value


def _kernel_only(config):
    """Return a function running block 0's compiled loop alone (its arguments made once)."""
    from quad_attitude_sim.campaign import runs
    from quad_attitude_sim.control import batch
    captured = []
    original = batch.closed_loop_rows

    def capture(*args):
        captured.append([_copied(a) for a in args])
        return original(*args)
    batch.closed_loop_rows = capture
    try:
        runs.evaluate(config, 0)
    finally:
        batch.closed_loop_rows = original

    def run():
        for args in captured:
            original(*[_copied(a) for a in args])
    return run


def throughput(n, repeats=5, models_n=None):
    """Return the closed-loop campaign's body-steps per second against the bare kernel."""
    from quad_attitude_sim.campaign import config, runs
    models_n = models_n or max(1, n // 10)
    ideal = config.parse(dict(IDEAL, campaign=dict(IDEAL['campaign'], runs=n, block=n)))
    models = config.parse(dict(MODELS, campaign=dict(MODELS['campaign'], runs=models_n,
                                                     block=models_n)))
    steps = ideal.steps
    sizes = {'bare': n, 'closed': n, 'kernel_only': n, 'models': models_n}
    variants = {'bare': _bare(n, steps), 'closed': lambda: runs.evaluate(ideal, 0),
                'kernel_only': _kernel_only(ideal), 'models': lambda: runs.evaluate(models, 0)}
    load = _load()
    # The warm-up run compiles or loads every signature; the best of the repeats counts.
    seconds, _ = interleaved(variants, repeats)
    rate = {name: sizes[name] * steps / min(times) for name, times in seconds.items()}
    return {'n': n, 'models_n': models_n, 'steps': steps, 'load': load, 'load_after': _load(),
            'body_steps_per_s': rate, 'ns_per_body_step': {k: 1e9 / v for k, v in rate.items()},
            'ratio': rate['closed'] / rate['bare'],
            'kernel_only_ratio': rate['kernel_only'] / rate['bare'],
            'models_ratio': rate['models'] / rate['bare']}


def policy_file(path):
    """Write an ONNX MLP 9 -> 64 -> 64 -> 3 (tanh), the PD law -tanh(6 e + 0.6 omega)."""
    import onnx
    from onnx import helper, numpy_helper
    first = np.zeros((9, 64), dtype=np.float32)
    for j in range(3):
        first[j, j], first[3 + j, j], first[j, 3 + j], first[3 + j, 3 + j] = 6, 0.6, -6, -0.6
    middle = np.eye(64, dtype=np.float32)
    last = np.zeros((64, 3), dtype=np.float32)
    for j in range(3):
        last[j, j], last[3 + j, j] = -0.5, 0.5
    nodes = [helper.make_node('MatMul', ['obs', 'w1'], ['a']),
             helper.make_node('Tanh', ['a'], ['h']),
             helper.make_node('MatMul', ['h', 'w2'], ['b']),
             helper.make_node('Tanh', ['b'], ['g']),
             helper.make_node('MatMul', ['g', 'w3'], ['action'])]
    graph = helper.make_graph(
        nodes, 'policy',
        [helper.make_tensor_value_info('obs', onnx.TensorProto.FLOAT, ['batch', 9])],
        [helper.make_tensor_value_info('action', onnx.TensorProto.FLOAT, ['batch', 3])],
        [numpy_helper.from_array(first, 'w1'), numpy_helper.from_array(middle, 'w2'),
         numpy_helper.from_array(last, 'w3')])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid('', 17)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def controllers(n=4096, repeats=3):
    """Return the body-steps per second of one block flown by each controller kind."""
    from quad_attitude_sim.campaign import config, controllers as kinds
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if root not in sys.path:
        sys.path.insert(0, root)
    block = dict(IDEAL['campaign'], runs=n, block=n)
    parsed = {'reference': config.parse(dict(IDEAL, campaign=block))}
    flown = dict(FLOWN, policy={'kind': 'policy', 'target': policy_file(os.path.join(
        tempfile.mkdtemp(prefix='campaign_policy_'), 'mlp64.onnx'))})
    for name, section in flown.items():
        parsed[name] = config.parse(dict(IDEAL, campaign=block, controller=section))
        kinds.check(parsed[name])
    steps = parsed['reference'].steps
    load = _load()
    flights = {name: (lambda c=c: kinds.evaluate_block(c, 0)) for name, c in parsed.items()}
    # The warm-up run compiles or loads every kernel; the best of the repeats counts.
    seconds, _ = interleaved(flights, repeats)
    # The compiled kinds' blocks take a fraction of the others': twice as many repeats
    # again, alternated among themselves, so that a burst of the machine's load misses
    # some of them.
    more, _ = interleaved({name: flights[name] for name in FAST}, 2 * repeats, warmup=0)
    for name in FAST:
        seconds[name] += more[name]
    rate = {name: n * steps / min(times) for name, times in seconds.items()}
    return {'n': n, 'steps': steps, 'load': load, 'load_after': _load(),
            'body_steps_per_s': rate,
            'ratio': {name: rate[name] / rate['reference'] for name in flown}}


def rotors(n=4096, repeats=5):
    """Return the body-steps per second of one block with the rotors against the reference."""
    from quad_attitude_sim.campaign import config, runs
    block = dict(IDEAL['campaign'], runs=n, block=n)
    parsed = {'reference': config.parse(dict(IDEAL, campaign=block)),
              'rotors': config.parse(dict(ROTORS, campaign=block))}
    steps = parsed['reference'].steps
    load = _load()
    # Alternated runs; the warm-up run compiles or loads both kernels; the best counts.
    seconds, _ = interleaved({name: (lambda c=c: runs.evaluate(c, 0))
                              for name, c in parsed.items()}, repeats)
    rate = {name: n * steps / min(times) for name, times in seconds.items()}
    return {'n': n, 'steps': steps, 'load': load, 'load_after': _load(),
            'body_steps_per_s': rate, 'ratio': rate['rotors'] / rate['reference']}


# config/imu_adis16448.yaml's gyro, as the estimator's sensors default to its noise.
ADIS_GYRO = {'noise_density': 3.3937e-04, 'bias_random_walk': 3.8785e-05}


def estimator(n=4096, repeats=3):
    """Return the body-steps per second of one block with the estimator, and without it."""
    from quad_attitude_sim.campaign import config, runs
    block = dict(IDEAL['campaign'], runs=n, block=n)
    parsed = {'ideal': config.parse(dict(IDEAL, campaign=block)),
              'reference': config.parse(dict(IDEAL, campaign=block, gyro=ADIS_GYRO)),
              'estimator': config.parse(dict(IDEAL, campaign=block, gyro=ADIS_GYRO,
                                             estimator={}))}
    steps = parsed['reference'].steps
    load = _load()
    # The warm-up run compiles or loads every kernel; the best of the repeats counts.
    seconds, _ = interleaved({name: (lambda c=c: runs.evaluate(c, 0))
                              for name, c in parsed.items()}, repeats)
    rate = {name: n * steps / min(times) for name, times in seconds.items()}
    return {'n': n, 'steps': steps, 'load': load, 'load_after': _load(),
            'body_steps_per_s': rate, 'ratio': rate['estimator'] / rate['reference'],
            'ideal_ratio': rate['estimator'] / rate['ideal']}


_TWO_PROCESSES = """
import sys, time
sys.path.insert(0, {root!r})
from benchmarks import campaign as b
run = b._bare(16384, 100)
run()
start = time.perf_counter()
for _ in range(20):
    run()
print(time.perf_counter() - start)
"""


def machine_floor(repeats=3):
    """Return the speed-up of 2 processes running the bare kernel at once against 1."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = _TWO_PROCESSES.format(root=root)

    def together(k):
        children = [subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE,
                                     text=True) for _ in range(k)]
        return max(float(c.communicate()[0]) for c in children)
    one, two = [], []
    for _ in range(repeats):
        one.append(together(1))
        two.append(together(2))
    return {'one_s': min(one), 'two_s': min(two), 'speedup': 2.0 * min(one) / min(two)}


def cluster(runs=131_072, block=16_384, repeats=3):
    """Return the times of one campaign on local clusters of 1 and 2 worker processes."""
    import distributed
    from quad_attitude_sim.campaign import config, runner
    c = config.parse(dict(IDEAL, campaign=dict(IDEAL['campaign'], runs=runs, block=block)))
    warm = config.parse(dict(IDEAL, campaign=dict(IDEAL['campaign'], runs=64, block=16)))
    out = {'runs': runs, 'block': block, 'load': _load()}
    # Both clusters up and warm at once, then their runs interleaved, so that a change of
    # the machine's load hits both alike.
    with tempfile.TemporaryDirectory() as folder, runner.local_cluster(1) as one, \
            runner.local_cluster(2) as two, \
            distributed.Client(one) as client_one, distributed.Client(two) as client_two:
        clients = {1: client_one, 2: client_two}
        seconds = {1: [], 2: []}
        for workers, client in clients.items():
            runner.run(warm, os.path.join(folder, f'warm{workers}'), client=client)
        per_task = {1: [], 2: []}
        for k in range(repeats):
            for workers, client in clients.items():
                with distributed.get_task_stream(client) as stream:
                    start = time.perf_counter()
                    runner.run(c, os.path.join(folder, f'{workers}-{k}'), client=client)
                    seconds[workers].append(time.perf_counter() - start)
                compute = [sum(s['stop'] - s['start'] for s in task['startstops']
                               if s['action'] == 'compute') for task in stream.data]
                per_task[workers].append(sum(compute) / max(1, len(compute)))
    out['1_workers_s'] = min(seconds[1])
    out['2_workers_s'] = min(seconds[2])
    # A block's compute time on a worker: equal on 1 and 2 workers when each has a core.
    out['block_compute_s'] = {w: min(v) for w, v in per_task.items()}
    out['ratio'] = out['1_workers_s'] / out['2_workers_s']
    out['load_after'] = _load()
    out['machine_two_process_speedup'] = machine_floor()['speedup']
    return out


def _tree_rss(pid):
    try:
        process = psutil.Process(pid)
        total = process.memory_info().rss
        for child in process.children(recursive=True):
            try:
                total += child.memory_info().rss
            except psutil.Error:
                pass
        return total
    except psutil.Error:
        return 0


def million(runs=1_000_000, workers=2, out=None):
    """Run ``study campaign`` of runs closed loops of 4 s; return wall time and peak memory."""
    import yaml
    folder = out or tempfile.mkdtemp(prefix='campaign_million_')
    os.makedirs(folder, exist_ok=True)
    document = dict(IDEAL, campaign={'runs': runs, 'duration': 4.0, 'seed': 1,
                                     'block': 16_384})
    path = os.path.join(folder, 'million.yaml')
    with open(path, 'w') as f:
        yaml.safe_dump(document, f)
    load = _load()
    start = time.perf_counter()
    process = subprocess.Popen([executable('study'), 'campaign', '--config', path, '--out',
                                os.path.join(folder, 'out'), '--workers', str(workers),
                                '--quiet'],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peak = [0]

    def watch():
        while process.poll() is None:
            peak[0] = max(peak[0], _tree_rss(process.pid))
            time.sleep(0.5)
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    output, _ = process.communicate()
    wall = time.perf_counter() - start
    watcher.join()
    return {'runs': runs, 'workers': workers, 'load_at_start': load, 'load_at_end': _load(),
            'wall_s': wall, 'runs_per_s': runs / wall, 'peak_rss_mib': peak[0] / 2 ** 20,
            'exit': process.returncode, 'folder': folder, 'output': output.splitlines()[-12:]}


def run(mode='full', with_million=False, with_cluster=True):
    """Return every figure of this module (see its docstring); mode 'full' or 'smoke'."""
    c = CONFIG[mode]
    figures = {'throughput': throughput(c['n'], repeats=c['repeats'])}
    ratios = {'throughput closed / bare': figures['throughput']['ratio']}
    figures['controllers'] = controllers(**c['controllers'])
    ratios['python controller / reference'] = figures['controllers']['ratio']['python']
    ratios['compiled law / reference'] = figures['controllers']['ratio']['compiled']
    figures['rotors'] = rotors(**c['rotors'])
    ratios['rotors / reference'] = figures['rotors']['ratio']
    figures['estimator'] = estimator(**c['estimator'])
    ratios['estimator / reference'] = figures['estimator']['ratio']
    if with_cluster:
        figures['cluster'] = cluster(**c['cluster'])
        ratios['cluster 2 / 1 workers'] = figures['cluster']['ratio']
    if with_million:
        figures['million'] = million()
    figures['ratios'] = ratios
    return figures


def table_lines(f):
    """Return the lines the runner prints for the figures of :func:`run`."""
    lines = []
    if 'throughput' in f:
        t = f['throughput']
        ns = t['ns_per_body_step']
        lines += [f'{"campaign: N=" + str(t["n"]) + " bare kernel / closed loop":<44} '
                  f'{ns["bare"]:>12.4g} {ns["closed"]:>12.4g} ns/body-step',
                  f'{"campaign: compiled loop alone / with models":<44} '
                  f'{ns["kernel_only"]:>12.4g} {ns["models"]:>12.4g} ns/body-step '
                  f'(models N={t["models_n"]})']
    if 'controllers' in f:
        c = f['controllers']
        rate = c['body_steps_per_s']
        ratio = c['ratio']
        lines.append(f'{"campaign: N=" + str(c["n"]) + " reference / python / compiled":<44} '
                     f'{rate["reference"]:>12.4g} {rate["python"]:>12.4g} '
                     f'{rate["compiled"]:>12.4g} body-steps/s (geometric law '
                     f'{rate["geometric"]:.4g}, policy MLP 64 x 64 {rate["policy"]:.4g})')
        lines.append(f'{"campaign: N=" + str(c["n"]) + " / reference: python, compiled":<44} '
                     f'{ratio["python"]:>12.3f} {ratio["compiled"]:>12.3f} x (geometric law '
                     f'{ratio["geometric"]:.3f} x, policy {ratio["policy"]:.3f} x; load '
                     f'{c["load"]} to {c["load_after"]})')
    if 'rotors' in f:
        r = f['rotors']
        rate = r['body_steps_per_s']
        lines.append(f'{"campaign: N=" + str(r["n"]) + " reference / with the rotors":<44} '
                     f'{rate["reference"]:>12.4g} {rate["rotors"]:>12.4g} body-steps/s '
                     f'({r["ratio"]:.2f} x)')
    if 'estimator' in f:
        e = f['estimator']
        rate = e['body_steps_per_s']
        lines.append(f'{"campaign: N=" + str(e["n"]) + " reference / estimator":<44} '
                     f'{rate["reference"]:>12.4g} {rate["estimator"]:>12.4g} body-steps/s '
                     f'({e["ratio"]:.2f}x; the ideal plant {rate["ideal"]:.4g})')
    if 'cluster' in f:
        c = f['cluster']
        lines.append(f'{"campaign: " + str(c["runs"]) + " runs, 1 / 2 workers":<44} '
                     f'{c["1_workers_s"]:>12.4g} {c["2_workers_s"]:>12.4g} s (two bare '
                     f'processes: {c["machine_two_process_speedup"]:.2f}x one)')
    if 'million' in f:
        m = f['million']
        lines.append(f'{"campaign: 1e6 runs of 4 s, 2 workers":<44} {m["wall_s"]:>12.4g} s '
                     f'{m["peak_rss_mib"]:>8.0f} MiB peak, exit {m["exit"]}')
    return lines


def main(argv=None):
    """Print the figures' lines and JSON (``--smoke`` for a moment, ``--million`` for 1e6)."""
    parser = argparse.ArgumentParser(prog='python -m benchmarks.campaign',
                                     description=__doc__.splitlines()[1])
    parser.add_argument('--smoke', action='store_true')
    parser.add_argument('--million', action='store_true')
    parser.add_argument('--no-cluster', action='store_true')
    parser.add_argument('--controllers', action='store_true',
                        help="only the controllers' figures (the kinds against the reference)")
    args = parser.parse_args(argv)
    mode = 'smoke' if args.smoke else 'full'
    if args.controllers:
        figures = {'controllers': controllers(**CONFIG[mode]['controllers'])}
        figures['ratios'] = {f'{name} / reference': value
                             for name, value in figures['controllers']['ratio'].items()}
    else:
        figures = run(mode, args.million, not args.no_cluster)
    print('\n'.join(table_lines(figures)))
    print(json.dumps(figures, indent=1, default=str))
    return 0


if __name__ == '__main__':
    sys.exit(main())
