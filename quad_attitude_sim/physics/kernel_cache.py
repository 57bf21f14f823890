"""
The kernels' compile and disk cache: numba dispatchers cached per source version.

A model that is off is a None argument, and numba compiles the function once per
combination of None and array arguments (a signature), with the branches of the off
models removed. A signature compiles where it is first used, once: a first call that
must compile says so first, in one line on stderr (the kernel and its models, that it
happens once, about how long, where it is cached), and compiles its own signature only.
A user that knows what it will call compiles it ahead with :func:`prepare`, with a
progress bar (the vector environment, the campaign runner, fleet_sim); each kernel
module's ``signatures()`` lists the combinations the package uses, and
:mod:`..cli.warm` (``make warm``, optional) compiles them all in parallel processes.

Compiled code is cached on disk by :func:`jit`'s cache: in :func:`cache_dir`, one
directory per digest of the kernels' sources (:func:`sources_digest`), under
``NUMBA_CACHE_DIR`` or ``~/.cache/quad_attitude_sim/numba`` (:func:`cache_root`). The
digest is of the contents alone, so the installed copy and the source tree it was built
from share their entries, and a cache written by another source version is never loaded;
other versions' directories are pruned (:func:`prune`). A directory that cannot be
written (read-only, full) leaves the kernels compiled in memory, after one warning line.

:mod:`.compiled` re-exports these names for its callers.
"""

import functools
import hashlib
import importlib
import inspect
import os
import pathlib
import pickle
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import uuid

import numba
import numba.core.caching


# No fastmath: CPython's rounding, bit for bit. error_model='numpy': no zero check on
# division, so the loops vectorise.
_OPTIONS = {'error_model': 'numpy', 'nogil': True}


def _absent(value):
    return isinstance(value, (numba.types.NoneType, numba.types.Omitted))


_PACKAGE = pathlib.Path(__file__).resolve().parent.parent
# Every layer a kernel may compile functions from (not ros/ or cli/, which no kernel uses).
_KERNEL_SOURCES = ('physics', 'sim', 'control', 'envs')


@functools.lru_cache(maxsize=None)
def sources_digest():
    """
    Return the SHA-256 (hex) of every source file a kernel may compile in: names and bytes.

    The contents only, not the paths or times: the installed copy and the source tree
    it was built from have one digest, so they share one cache.
    """
    digest = hashlib.sha256()
    for layer in _KERNEL_SOURCES:
        for path in sorted((_PACKAGE / layer).glob('*.py')):
            digest.update(f'{layer}/{path.name}'.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_root():
    """
    Return the folder of every source version's cache: ``NUMBA_CACHE_DIR`` if set.

    Otherwise ``$XDG_CACHE_HOME/quad_attitude_sim/numba``, with ``~/.cache`` for an
    unset ``XDG_CACHE_HOME``. Raises RuntimeError when there is no home to put it in.
    """
    configured = os.environ.get('NUMBA_CACHE_DIR', '')
    if configured:
        return pathlib.Path(configured)
    base = os.environ.get('XDG_CACHE_HOME', '')
    return (pathlib.Path(base) if base else pathlib.Path.home() / '.cache') / PREFIX / 'numba'


def cache_dir():
    """Return the directory of this source version's compiled kernels (:func:`cache_root`)."""
    return cache_root() / f'{PREFIX}-{sources_digest()[:16]}'


PREFIX = 'quad_attitude_sim'
# A sibling cache (another source version's) untouched for this long is pruned.
STALE_S = 3600.0


class _Store:
    """The process's view of the cache directory: usable or not (and why), warned, pruned."""

    checked = False
    reason = None      # why nothing is written, or None
    warned = False
    pruned = False
    marked = False
    quiet = threading.local()

    @classmethod
    def writable(cls):
        """Return True when kernels can be saved; else warn once (the reason) on stderr."""
        if not cls.checked:
            cls.checked = True
            try:
                directory = cache_dir()
                directory.mkdir(parents=True, exist_ok=True)
                tempfile.TemporaryFile(dir=directory).close()
                # A use keeps this version's cache from being pruned as stale.
                os.utime(directory)
            except (OSError, RuntimeError) as error:
                cls.refuse(error)
        return cls.reason is None

    @classmethod
    def used(cls):
        """Mark this version's cache as in use, once a process (a used one is not pruned)."""
        if not cls.checked and not cls.marked:
            cls.marked = True
            try:
                os.utime(cache_dir())
            except (OSError, RuntimeError):
                pass

    @classmethod
    def refuse(cls, error):
        """Stop saving kernels; say so on stderr once, with the reason."""
        cls.reason = cls.reason or _reason(error)
        if not cls.warned:
            cls.warned = True
            print(f'{PREFIX}: warning: compiled kernels are not cached, each process compiles '
                  f'them in memory: {cls.reason}', file=sys.stderr, flush=True)


def _reason(error):
    if isinstance(error, OSError) and error.strerror:
        where = f': {error.filename}' if error.filename else ''
        return f'{error.strerror}{where}'
    return str(error)


class _Locator(numba.core.caching._CacheLocator):
    """numba's cache locator for the package's kernels: :func:`cache_dir`, stamped by digest."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno

    def ensure_cache_path(self):
        if not _Store.writable():
            raise OSError(_Store.reason)

    def get_cache_path(self):
        try:
            return str(cache_dir())
        except RuntimeError:
            return ''

    def get_source_stamp(self):
        return sources_digest()

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        return cls(py_func, py_file)


class _Impl(numba.core.caching.CompileResultCacheImpl):
    _locator_classes = [_Locator]


class _Cache(numba.core.caching.FunctionCache):
    """
    numba's on-disk cache of one kernel, in :func:`cache_dir` with the digest as its stamp.

    An entry is loaded only by the source version that wrote it (any kernel source
    edited: another directory, another stamp). A first call that must compile says so
    on stderr first (:func:`announce`). An unreadable entry or index is compiled again
    and written anew; a directory that cannot be written (read-only, full) leaves the
    kernels compiled in memory, with one warning line; neither fails.
    """

    _impl_class = _Impl

    def load_overload(self, sig, target_context):
        try:
            loaded = super().load_overload(sig, target_context)
        except Exception:
            loaded = None
        if loaded is None and not getattr(_Store.quiet, 'on', False):
            announce([(self._py_func, sig)])
        elif loaded is not None:
            _Store.used()
        return loaded

    def save_overload(self, sig, data):
        if not _Store.writable():
            return
        try:
            try:
                super().save_overload(sig, data)
            except (pickle.UnpicklingError, EOFError, ValueError, AttributeError, TypeError):
                # An index that does not read back (torn, foreign): start it again.
                self._cache_file.flush()
                super().save_overload(sig, data)
        except OSError as error:
            _Store.refuse(error)
            return
        if not _Store.pruned:
            _Store.pruned = True
            prune()


def jit(function):
    """Compile function with numba (nopython), cached on disk by :class:`_Cache`."""
    dispatcher = numba.njit(**_OPTIONS)(function)
    dispatcher._cache = _Cache(dispatcher.py_func)
    return dispatcher


# Compiling where a kernel is first used -------------------------------------------------

# Arguments whose value switches a model on (None: off), and the model's name.
_MODELS = {'tensor': 'full inertia tensor', 'actuator': 'actuator lag', 'lag': 'actuator lag',
           'speeds': 'rotors', 'rotors': 'rotors', 'faults': 'sensor faults',
           'estimator': 'estimator'}
# Seconds of one core to compile each kernel's first signature in a process (with the
# functions it shares with the others) and each further one: the announcement's estimate.
_ESTIMATE_S = {'rk4_rows': (7.0, 4.0), 'rk4_model_rows': (9.0, 6.0),
               'normalize_rows': (2.0, 1.5), 'plant_rows': (9.0, 7.0),
               'step_rows': (8.0, 4.0), 'observe_rows': (1.5, 0.5),
               'closed_loop_rows': (14.0, 9.0)}
# Seconds for a worker process to start (numba's import).
_START_S = 2.0


def describe(py_func, sig):
    """Return a kernel's name and its signature's models, e.g. 'plant_rows (rotors)'."""
    names = list(inspect.signature(py_func).parameters)
    switches = [name for name in names if name in _MODELS]
    if not switches:
        return py_func.__name__
    on = [_MODELS[name] for name, value in zip(names, sig)
          if name in _MODELS and not _absent(value)]
    return f"{py_func.__name__} ({', '.join(on) or 'no model'})"


def estimate_s(name, count):
    """Return the seconds to compile count signatures of kernel name in one process, roughly."""
    first, further = _ESTIMATE_S.get(name, (10.0, 8.0))
    return first + (count - 1) * further if count else 0.0


def _spread(kernels, processes):
    """Return [[(name, count)]]: kernels {name: count} over processes, longest first (LPT)."""
    bins = [[] for _ in range(max(1, min(processes, len(kernels))))]
    load = [0.0] * len(bins)
    for name, count in sorted(kernels.items(), key=lambda kv: -estimate_s(*kv)):
        k = load.index(min(load))
        bins[k].append((name, count))
        load[k] += estimate_s(name, count)
    return bins


def _duration(seconds):
    if seconds < 90:
        return f'about {max(5, round(seconds / 5) * 5):.0f} s'
    return f'about {round(seconds / 60):.0f} min'


def announce(signatures, processes=1):
    """
    Say on stderr, in one line, that signatures [(py_func, sig)] compile now, before they do.

    The kernels and their models, that this happens once (later calls and processes load
    them), the time it takes roughly (shared over processes) and where they are cached.
    """
    count = len(signatures)
    kernels = {}
    for f, _ in signatures:
        kernels[f.__name__] = kernels.get(f.__name__, 0) + 1
    if count <= 3:
        what = ', '.join(describe(f, sig) for f, sig in signatures)
    else:
        what = 'of ' + ', '.join(name if n == 1 else f'{name} ({n} model combinations)'
                                 for name, n in kernels.items())
    label = 'kernel' if count == 1 else f'{count} kernel signatures'
    seconds = max(sum(estimate_s(*job) for job in work) for work in _spread(kernels, processes))
    if processes > 1:
        seconds += _START_S
    if _Store.writable():
        where = f'cached in {cache_dir()}'
    else:
        where = 'not cached: in memory, for this process only'
    print(f'{PREFIX}: compiling the {label} {what}, once for this source version and '
          f'machine: {_duration(seconds)}; {where}', file=sys.stderr, flush=True)


def _ready(kernel, sig):
    """Return True when kernel's sig is in this process or in the cache (a load, no compile)."""
    if tuple(sig) in kernel.overloads:
        return True
    cache = kernel._cache
    try:
        key = cache._index_key(sig, kernel.targetctx.codegen())
        name = cache._cache_file._load_index().get(key)
        return name is not None and os.path.exists(cache._cache_file._data_path(name))
    except Exception:
        return False


def cores():
    """Return the number of cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


class _Quiet:
    """Within: a compile is not announced (the caller announced it)."""

    def __enter__(self):
        self.before = getattr(_Store.quiet, 'on', False)
        _Store.quiet.on = True

    def __exit__(self, *exc):
        _Store.quiet.on = self.before


def _bins(jobs, processes):
    """Split jobs [(kernel, sigs)] over processes (:func:`_spread`): [[(module, name, sigs)]]."""
    by_name = {kernel.py_func.__name__: (kernel, sigs) for kernel, sigs in jobs}
    spread = _spread({name: len(sigs) for name, (_, sigs) in by_name.items()}, processes)
    return [[(by_name[name][0].py_func.__module__, name, by_name[name][1]) for name, _ in work]
            for work in spread]


def _compile_elsewhere(jobs, processes, bar):
    """Compile jobs in worker processes, each kernel whole in one process; wait for all."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(_PACKAGE.parent)] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    workers = []
    for work in _bins(jobs, processes):
        # A file, not a pipe, for what a worker says on stderr: it never blocks on it.
        errors = tempfile.TemporaryFile()
        try:
            worker = subprocess.Popen(
                [sys.executable, '-c', f'import sys\nfrom {__name__} import _work\n'
                 'sys.exit(_work(sys.stdin.buffer, sys.stdout))'],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=errors, env=env)
            worker.stdin.write(pickle.dumps(work))
            worker.stdin.close()
        except OSError:
            # No worker: its kernels are compiled in this process.
            errors.close()
            continue
        workers.append((worker, errors))

    def follow(worker):
        for _ in worker.stdout:
            if bar is not None:
                bar.update(1)

    readers = [threading.Thread(target=follow, args=(w,), daemon=True) for w, _ in workers]
    for reader in readers:
        reader.start()
    for (worker, errors), reader in zip(workers, readers):
        reader.join()
        if worker.wait() != 0:
            # What it did not compile is compiled in this process; say why it failed.
            errors.seek(0)
            sys.stderr.write(errors.read().decode(errors='replace'))
        errors.close()


def _work(source, out):
    """In a worker process: compile the pickled [(module, kernel, sigs)], a line for each."""
    with _Quiet():
        for module, name, sigs in pickle.load(source):
            kernel = getattr(importlib.import_module(module), name)
            for sig in sigs:
                kernel.compile(sig)
                print(describe(kernel.py_func, sig), file=out, flush=True)
    return 0


def prepare(examples, progress=False, processes=1, load=True):
    """
    Compile (or load) the signatures of examples before their first call; say it if compiling.

    examples: (kernel, arguments) pairs, a kernel made by :func:`jit` and the arguments
    of a call of it (only their types count; nothing runs). Those not in the cache
    are announced on stderr in one line (:func:`announce`) and compiled, in this
    process or, with processes > 1 and more than one kernel to compile, in up to
    that many worker processes, each compiling whole kernels (every signature of a
    kernel in one process: numba rewrites a kernel's index file without a lock).
    progress: a progress bar on stderr while they compile. load: load every signature
    into this process (else only fill the cache). Returns the number compiled.
    """
    wanted = {}
    for kernel, args in examples:
        sig = tuple(kernel.typeof_pyval(a) for a in args)
        if sig not in wanted.setdefault(kernel, []):
            wanted[kernel].append(sig)
    missing = [(k, [s for s in sigs if not _ready(k, s)]) for k, sigs in wanted.items()]
    missing = [(k, sigs) for k, sigs in missing if sigs]
    count = sum(len(sigs) for _, sigs in missing)
    if count:
        elsewhere = processes > 1 and len(missing) > 1 and _Store.writable()
        announce([(k.py_func, s) for k, sigs in missing for s in sigs],
                 min(processes, len(missing)) if elsewhere else 1)
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=count, desc='compiling', unit='kernel', file=sys.stderr,
                       leave=False)
        try:
            if elsewhere:
                _compile_elsewhere(missing, processes, bar)
                missing = [(k, [s for s in sigs if not _ready(k, s)]) for k, sigs in missing]
            with _Quiet():
                for kernel, sigs in missing:
                    for sig in sigs:
                        kernel.compile(sig)
                        if bar is not None:
                            bar.update(1)
        finally:
            if bar is not None:
                bar.close()
    if load:
        with _Quiet():
            for kernel, sigs in wanted.items():
                for sig in sigs:
                    kernel.compile(sig)
    return count


def prune():
    """
    Remove the caches of other source versions untouched for :data:`STALE_S`; return names.

    Safe beside other processes: a directory is renamed away first (atomic), so a
    process still using it writes a new one; a recent one is kept (a process of that
    version may be running). Also removes the kernels' files of the package's earlier
    cache beside the sources (``__pycache__/*.nbi``, ``*.nbc``).
    """
    removed = []
    now = time.time()
    try:
        root, current = cache_root(), cache_dir().name
        entries = list(root.iterdir())
    except (OSError, RuntimeError):
        entries = []
    for entry in entries:
        name = entry.name
        pruned = name.startswith(f'.{PREFIX}-') and '.pruned-' in name
        if not (pruned or (name.startswith(f'{PREFIX}-') and name != current)):
            continue
        try:
            if now - entry.stat().st_mtime < STALE_S:
                continue
            if not pruned:
                moved = root / f'.{name}.pruned-{uuid.uuid4().hex[:8]}'
                os.rename(entry, moved)
                entry = moved
        except OSError:
            continue
        shutil.rmtree(entry, ignore_errors=True)
        removed.append(name)
    for layer in _KERNEL_SOURCES:
        for path in (_PACKAGE / layer / '__pycache__').glob('*.nb[ic]'):
            try:
                path.unlink()
                removed.append(path.name)
            except OSError:
                pass
    return removed


def entry(kernel, args):
    """
    Return kernel's compiled entry point for the types of args (compiled or loaded now).

    A call of it skips the dispatcher's typing of every argument, a walk in Python for a
    record (a namedtuple of arrays) at each call. The caller keeps it for arguments of
    these same types only (the same models None, each array of the same dtype, number
    of dimensions and layout), and takes another for any other.
    """
    sig = tuple(kernel.typeof_pyval(a) for a in args)
    kernel.compile(sig)
    return kernel.overloads[sig].entry_point


def dispatchers():
    """Return every compiled entry point (made by :func:`jit`) of the loaded package modules."""
    found = []
    for name, module in list(sys.modules.items()):
        if name.startswith('quad_attitude_sim.'):
            found += [v for v in vars(module).values()
                      if isinstance(v, numba.core.registry.CPUDispatcher)
                      and isinstance(getattr(v, '_cache', None), _Cache)]
    return found
