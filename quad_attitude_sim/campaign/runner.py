"""
Running a campaign: its blocks on this process, on local worker processes, or on a cluster.

:func:`run` evaluates every block (:func:`.runs.evaluate`) and writes each block's rows
as soon as they arrive to ``OUT/parts/block-NNNNNN.parquet`` (written to a temporary
name, then renamed, so a part file is whole or absent). When every block is there it
streams the parts, in block order, into ``OUT/results.parquet`` (one row group per
block); memory holds a few blocks at a time, never the campaign.

Where the blocks run: ``workers=1`` in this process; more, on a local Dask distributed
cluster of that many worker processes (one thread each: each kernel call is
single-threaded, so a worker per core uses every core); ``scheduler='tcp://HOST:8786'``
on an existing Dask cluster. Dask re-runs the blocks of a worker that died on the
others; a block's result depends on its index alone, so a re-run gives the same rows.
If the runner itself stops, ``resume=True`` runs only the blocks whose part file is
missing (the folder remembers which campaign it holds, and refuses another).

Before the first block the runner compiles (or loads) the closed-loop kernel for every
model combination the campaign can draw (:func:`prepare_kernels`), so the workers load
it from the cache rather than each compiling it; a remote cluster's machines, with their
own caches, compile on their first block.
"""

import hashlib
import json
import os
import time

import numpy as np

from . import config as configuration
from . import controllers
from .config import PRODUCT_AXES
from .controllers import evaluate_block as evaluate

__all__ = ['RESULTS', 'WORKER_CONFIG', 'block_columns', 'block_table', 'digest',
           'local_cluster', 'model_combinations', 'prepare_kernels', 'read', 'run']

RESULTS = 'results.parquet'
_PARTS = 'parts'
_STATE = 'campaign.json'
_CONFIGS = {}
# Floats do not dictionary-encode well; LZ4 writes a block in a third of the default's
# time at a smaller size, so the runner's writing keeps up with more workers.
_PARQUET = {'use_dictionary': False, 'compression': 'lz4'}


def digest(source):
    """Return the identity of a campaign: a hash of its configuration mapping."""
    text = json.dumps(source, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _config(source):
    """Return the parsed Config of a source mapping, parsed once per process."""
    key = digest(source)
    if key not in _CONFIGS:
        _CONFIGS[key] = configuration.parse(source)
    return _CONFIGS[key]


def block_columns(source, block):
    """Evaluate block of the campaign source (a worker's task); return its columns."""
    return evaluate(_config(source), block)


def block_table(columns):
    """
    Return a block's columns as a pyarrow Table (int64 seeds, float64, bool, strings).

    A figure that was not reached (NaN) is stored as null, so that tables compare
    equal value for value (``pyarrow.Table.equals``).
    """
    import pyarrow as pa

    def column(values):
        values = np.asarray(values)
        kind = {'i': pa.int64(), 'b': pa.bool_(), 'O': pa.string(), 'U': pa.string()}.get(
            values.dtype.kind, pa.float64())
        return pa.array(values, type=kind, from_pandas=True)
    return pa.table({name: column(values) for name, values in columns.items()})


def _part(out, block):
    return os.path.join(out, _PARTS, f'block-{block:06d}.parquet')


def _expected_rows(config, block):
    return min(config.block, config.runs - block * config.block)


def _written(config, out):
    """Return the blocks whose part file is complete."""
    import pyarrow.parquet as pq
    done = set()
    folder = os.path.join(out, _PARTS)
    if not os.path.isdir(folder):
        return done
    for name in os.listdir(folder):
        if not (name.startswith('block-') and name.endswith('.parquet')):
            continue
        block = int(name[6:12])
        try:
            rows = pq.read_metadata(os.path.join(folder, name)).num_rows
        except (OSError, ValueError):
            continue
        if block < config.blocks and rows == _expected_rows(config, block):
            done.add(block)
    return done


def _prepare(config, out, resume):
    """Make the output folder; return the blocks already written (resume) or none."""
    os.makedirs(os.path.join(out, _PARTS), exist_ok=True)
    state = os.path.join(out, _STATE)
    key = digest(config.source)
    controller = controllers.identity(config)
    if os.path.exists(state):
        with open(state) as f:
            stored = json.load(f)
        held = stored.get('digest')
        if resume and held != key:
            raise configuration.ParameterError(
                '--resume', out, f'the folder holds another campaign ({held}, this one is '
                f'{key}): give another --out, or run without --resume to replace it')
        if resume and stored.get('controller', {'kind': 'reference'}) != controller:
            raise configuration.ParameterError(
                '--resume', out, f"the folder's blocks were flown by another controller "
                f'({stored.get("controller")}, now {controller}): run without --resume')
    if not resume:
        for name in os.listdir(os.path.join(out, _PARTS)):
            os.remove(os.path.join(out, _PARTS, name))
        if os.path.exists(os.path.join(out, RESULTS)):
            os.remove(os.path.join(out, RESULTS))
    with open(state, 'w') as f:
        json.dump({'digest': key, 'runs': config.runs, 'block': config.block,
                   'config': config.source, 'controller': controller}, f, indent=1,
                  default=repr)
    return _written(config, out) if resume else set()


def _write_part(out, block, columns):
    import pyarrow.parquet as pq
    path = _part(out, block)
    pq.write_table(block_table(columns), path + '.tmp', **_PARQUET)
    os.replace(path + '.tmp', path)


def _combine(config, out):
    """Stream the parts, in block order, into one results file; return its path."""
    import pyarrow.parquet as pq
    path = os.path.join(out, RESULTS)
    target = pq.read_schema(_part(out, 0))
    with pq.ParquetWriter(path + '.tmp', target, **_PARQUET) as writer:
        for block in range(config.blocks):
            writer.write_table(pq.read_table(_part(out, block)).cast(target))
    os.replace(path + '.tmp', path)
    return path


def _bar(config, done, progress):
    from tqdm import tqdm
    return tqdm(total=config.runs, initial=done, unit='run', unit_scale=True,
                disable=not progress, smoothing=0.1, dynamic_ncols=True,
                desc='campaign')


def _local(config, out, todo, bar, on_block):
    for block in todo:
        columns = evaluate(config, block)
        _write_part(out, block, columns)
        bar.update(len(columns['index']))
        if on_block is not None:
            on_block(block)


def _distributed(config, out, todo, bar, on_block, client):
    from distributed import as_completed
    source = config.source
    window = 2 * max(1, len(client.scheduler_info()['workers'])) + 2
    pending = list(todo)
    key = digest(source)
    futures = as_completed()

    def submit():
        if pending:
            block = pending.pop(0)
            futures.add(client.submit(block_columns, source, block, pure=False,
                                      key=f'campaign-{key}-{block}'))
    for _ in range(window):
        submit()
    for future in futures:
        columns = future.result()
        block = int(columns['index'][0]) // config.block
        future.release()
        _write_part(out, block, columns)
        bar.update(len(columns['index']))
        if on_block is not None:
            on_block(block)
        submit()


# Dask's worker profiler samples every task thread's stack every few ms; on a busy core it
# slows the kernel's host code measurably, and a campaign does not need it.
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.worker.profile.interval': '10s'}


def local_cluster(workers, processes=True):
    """
    Return a local Dask cluster of workers (one thread each) on this machine's loopback.

    processes=False: worker threads in this process, over Dask's in-process transport
    (the kernel releases the GIL). The workers' profiler is off (:data:`WORKER_CONFIG`).
    """
    import dask
    from distributed import LocalCluster
    with dask.config.set(WORKER_CONFIG):
        if processes:
            return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                host='127.0.0.1', dashboard_address='127.0.0.1:0')
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=False,
                            dashboard_address='127.0.0.1:0')


def model_combinations(config):
    """
    Return the (full inertia tensor, actuator lag) pairs config's runs can draw.

    A run has principal axes when every product draws exactly 0.0 (a fixed 0.0, a
    choice of it or its ``zero:`` probability) and the full tensor otherwise; the lag
    is off for an actuator_time_constant of exactly 0.0.
    """
    products = [config.sampled[f'inertia_p{axis}'] for axis in PRODUCT_AXES]
    principal = all((0.0, 0.0) in d.support() for d in products)
    full = any(part != (0.0, 0.0) for d in products for part in d.support())
    lag = config.sampled['actuator_time_constant'].support()
    return [(f, lagged) for f in (False, True) if (full if f else principal)
            for lagged in (False, True)
            if (any(part != (0.0, 0.0) for part in lag) if lagged else (0.0, 0.0) in lag)]


def prepare_kernels(config, progress=False):
    """
    Compile (or load) the closed-loop kernel for every model combination config can draw.

    With the configuration's estimator, its variant of each (the only ones it calls).

    Run before the blocks, so that each worker loads the kernels from the cache this
    process filled, none compiling them; announced on stderr when it compiles, with a
    progress bar with progress. Returns the number of signatures compiled.
    """
    from ..physics import compiled
    from .motors import kernel_signatures
    combinations = model_combinations(config)
    examples = kernel_signatures(config, combinations)
    return compiled.prepare(examples, progress=progress)


def run(config, out, workers=1, scheduler=None, resume=False, progress=False, on_block=None,
        client=None):
    """
    Run a campaign into folder out; return a dict of what was done.

    config: a :class:`~.config.Config`. workers: local worker processes (1: this
    process); scheduler: a Dask scheduler address (then workers is ignored); client:
    an existing ``distributed.Client`` to use instead. resume: keep the part files of
    this campaign already in out and run only the missing blocks. progress: show the
    progress bar (runs, runs per second, time left) on stderr. on_block(block) is
    called after each block is written. Returns {'results': path, 'blocks_run': n,
    'seconds': wall time, 'runs_per_second': ...}.
    """
    controllers.check(config)
    done = _prepare(config, out, resume)
    todo = [b for b in range(config.blocks) if b not in done]
    already = sum(_expected_rows(config, b) for b in done)
    if todo and config.kind not in controllers.NODE_KINDS:
        prepare_kernels(config, progress)
    start = time.perf_counter()
    with _bar(config, already, progress) as bar:
        if client is not None:
            _distributed(config, out, todo, bar, on_block, client)
        elif scheduler is not None or workers > 1:
            from distributed import Client
            if scheduler is not None:
                with Client(scheduler) as remote:
                    _distributed(config, out, todo, bar, on_block, remote)
            else:
                with local_cluster(workers) as cluster, Client(cluster) as local:
                    _distributed(config, out, todo, bar, on_block, local)
        else:
            _local(config, out, todo, bar, on_block)
    seconds = time.perf_counter() - start
    ran = config.runs - already
    path = _combine(config, out)
    return {'results': path, 'blocks_run': len(todo), 'runs_run': ran, 'seconds': seconds,
            'runs_per_second': ran / seconds if seconds > 0 else float('nan'),
            'body_steps_per_second': ran * config.steps / seconds if seconds > 0 else
            float('nan')}


def read(path, sort=True):
    """Return the results file as a pyarrow Table, sorted by run index."""
    import pyarrow.parquet as pq
    table = pq.read_table(path)
    if sort:
        table = table.take(np.argsort(table.column('index').to_numpy(), kind='stable'))
    return table
