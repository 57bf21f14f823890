"""
The campaign kernel with a user's compiled control law in place of the reference cascade.

Free of ROS. A law (``controller.kind: compiled``, ``module:function``) is a numba
``njit`` function of one vehicle::

    saturated = law(t, x, p, s, u)

t the sample's time k step_size (s); x (11,) float64 what the controller reads: the
attitude [x, y, z, w] (body relative to world, ENU) in x[0:4], the gyro's reading
(body FLU, rad/s; the true rate while the gyro is off) in x[4:7] and the attitude
setpoint in force in x[7:11]; p (P,) float64 the vehicle's parameters, the columns its
module names in ``PARAMETERS``, in that order; s (S,) float64 the vehicle's own state,
``STATE`` = S values, zero before the first sample and kept between samples (an
integral, the last rate); u (3,) float64 the torque command it writes (N m). It returns
whether the command was cut on some axis (bool).

A module that sets ``ATTITUDE_ERROR = True`` gets x (16,): besides, the attitude error
q_e = conj(q / |q|) (x) q_sp the shorter way round (w >= 0,
:func:`.controller.attitude_error`) in x[11:15] and its rotation scale angle /
|vec(q_e)| (0 without a rotation, :func:`..physics.quaternion.rotation_scale`) in
x[15], so x[11:14] x[15] is the rotation vector (rad) from the attitude to the
setpoint, in the body frame. The kernel computes them for a chunk of vehicles at once
before it calls the law (the reference cascade's own passes, which vectorise), bit for
bit those functions (:func:`inputs` gives them from Python).

:func:`kernel` returns the closed loop of :func:`.batch.closed_loop_rows` with the law
fused in: per sample the law for every vehicle (after the attitude error's passes for a
law that takes it), then the figures, the disturbance, the plant step, the
renormalisation, the divergence hold and the gyro, with the same compiled passes of
:mod:`.batch`. A vehicle whose command is not finite is marked failed and commanded 0
from then on. Each law gets a kernel of its own, cached on disk under a key
that includes a hash of the law's module source (an edit of the module recompiles it)
and of every kernel source of the package.
"""

import hashlib
import types
from typing import NamedTuple

import numba
import numpy as np

from . import batch, controller, estimation_kernel
from ..physics import compiled, primitives, quaternion
from ..physics.compiled import quaternion_of, row3

__all__ = ['ERROR_INPUTS', 'INPUTS', 'LawRows', 'input_size', 'inputs', 'is_compiled',
           'kernel', 'law_rows']

# Values of x: attitude (4), rate (3), setpoint (4); with the attitude error q_e (4) and
# its rotation scale (1).
INPUTS = 11
ERROR_INPUTS = 16


def input_size(module):
    """Return the size of x for a law's module: ERROR_INPUTS with ATTITUDE_ERROR, else INPUTS."""
    return ERROR_INPUTS if getattr(module, 'ATTITUDE_ERROR', False) is True else INPUTS


def inputs(orientation, rate, setpoint, size=INPUTS):
    """
    Return x (size,) float64 of one vehicle as the kernel gives it to the law.

    orientation [x, y, z, w], rate (rad/s), setpoint [x, y, z, w]; size INPUTS, or
    ERROR_INPUTS for a law that takes the attitude error (the module docstring).
    """
    x = np.zeros(size)
    x[0:4], x[4:7], x[7:11] = orientation, rate, setpoint
    if size == ERROR_INPUTS:
        q = tuple(float(v) for v in x[0:4])
        error = controller.attitude_error(q, primitives.hypot4(*q), tuple(x[7:11]))
        x[11:15] = error
        x[15] = quaternion.rotation_scale(error)
    return x


class LawRows(NamedTuple):
    """A compiled law's rows of N vehicles: its parameters, its state and its input/output."""

    parameters: np.ndarray   # (N, P) float64, the module's PARAMETERS columns
    memory: np.ndarray       # (N, S) float64, the law's own state (zeroed at the start)
    failed: np.ndarray       # (N,) bool written: a command that was not finite
    inputs: np.ndarray       # (N, 11) float64 scratch: x ((N, 16) with the attitude error)
    out: np.ndarray          # (N, 3) float64 scratch: u
    error: np.ndarray        # (5, N) float64 scratch: q_e and its rotation scale (or (5, 0))


# The law of a kernel's copy of _law_chunk, and whether it takes the attitude error (bound
# by kernel(); never compiled as None).
_LAW = None
_ERROR = False


def _law_chunk(time, q, rate, run, law, loop, first, last):
    """Run the law of vehicles first..last (the error's passes first); write its torque and cut."""
    parameters, memory, failed, inputs, out = (law.parameters, law.memory, law.failed,
                                               law.inputs, law.out)
    torque, cut, error = loop.scratch[30:33], loop.flags[1], law.error
    if _ERROR:
        batch._error_chunk(time, q, run, error[0:4], first, last)
        batch._scale_chunk(error[0:4], error[4], first, last)
    for j in range(first, last):
        i = numba.uint64(j)
        x, u = inputs[i], out[i]
        x[0], x[1], x[2], x[3] = quaternion_of(q, i)
        x[4], x[5], x[6] = row3(rate, i)
        x[7], x[8], x[9], x[10] = batch.setpoint_of(time, run.step_time, run.target, i)
        if _ERROR:
            x[11], x[12], x[13], x[14], x[15] = (error[0, i], error[1, i], error[2, i],
                                                 error[3, i], error[4, i])
        u[0] = u[1] = u[2] = 0.0
        saturated = _LAW(time, x, parameters[i], memory[i], u)
        if not (np.isfinite(u[0]) and np.isfinite(u[1]) and np.isfinite(u[2])):
            failed[i] = True
        if failed[i]:
            u[0] = u[1] = u[2] = 0.0
            saturated = False
        torque[0, i], torque[1, i], torque[2, i] = u[0], u[1], u[2]
        cut[i] = saturated


def law_rows(closed, law, tensor, lag, estimator):
    """
    Run the closed loop of N vehicles under the law for run.steps steps; keep the figures.

    The template of :func:`kernel`'s copies, one per law (its _law_chunk calls the law).

    The arguments of :func:`.batch.closed_loop_rows`, its records but the law's in a
    :class:`.batch.Rows`, with law a :class:`LawRows` in place of the cascade's
    :class:`.batch.Law` (its memory zeroed and failed written here); with an estimator
    the law's attitude and rate are its estimate.
    """
    run, state, model, disturbance, gyro, loop = closed
    n = state.omega.shape[1]
    measured, memory, failed = loop.scratch[13:16], law.memory, law.failed
    for first in range(0, n, batch.CHUNK):
        last = min(first + batch.CHUNK, n)
        batch.start_chunk(run, state, disturbance, loop, first, last)
        for j in range(first, last):
            failed[j] = False
            for c in range(memory.shape[1]):
                memory[j, c] = 0.0
        counters = (0, 0, 0)
        for k in range(run.steps + 1):
            sample, counters = batch.sample_at(k, run, disturbance, gyro, counters, first, last)
            seen_q, seen_rate = state.q, measured if gyro.on else state.omega
            if estimator is not None:
                estimation_kernel.filter_chunk(estimator, seen_rate, k == 0, model.h, first,
                                               last)
                seen_q, seen_rate = estimator.attitude, estimator.rates
            _law_chunk(sample.time, seen_q, seen_rate, run, law, loop, first, last)
            batch.after_control(sample, closed, tensor, lag, None, None, estimator)


_KERNELS = {}


def is_compiled(function):
    """Return True when function is a numba-compiled (njit) function."""
    return isinstance(function, numba.core.registry.CPUDispatcher)


def source_hash(module):
    """Return the sha256 of a module's source file (hex)."""
    with open(module.__file__, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def kernel(law, module):
    """
    Return the compiled closed loop of law (a numba dispatcher) from module, and its key.

    A kernel of its own per law, with numba's on-disk cache keyed by the module's source
    hash besides the package's kernel sources: the same law loads its compiled kernel,
    an edited module compiles a new one. Returns (the kernel, taking :func:`law_rows`'s
    arguments; the 16-hex key).
    """
    if not is_compiled(law):
        raise TypeError(f'{law!r} is not a numba-compiled function (numba.njit)')
    key = hashlib.sha256(f'{module.__name__}:{law.__name__}:{source_hash(module)}'.encode()
                         ).hexdigest()[:16]
    if key in _KERNELS:
        return _KERNELS[key], key
    # Copies of the passes with the law a global, so numba compiles it into the loop.
    error = input_size(module) == ERROR_INPUTS
    chunk = types.FunctionType(_law_chunk.__code__, dict(globals(), _LAW=law, _ERROR=error),
                               f'_law_chunk_{key}')
    numba.extending.register_jitable(**compiled._OPTIONS)(chunk)
    function = types.FunctionType(law_rows.__code__, dict(globals(), _law_chunk=chunk),
                                  f'law_rows_{key}')
    function.__qualname__ = f'law_rows_{key}'
    function.__doc__ = law_rows.__doc__
    dispatcher = numba.njit(**compiled._OPTIONS)(function)
    cache = compiled._Cache(dispatcher.py_func)
    stamp = cache._cache_file._source_stamp
    cache._cache_file = numba.core.caching.IndexDataCacheFile(
        cache._cache_path, f'fused.law_rows-{key}', (stamp, key))
    dispatcher._cache = cache
    _KERNELS[key] = dispatcher
    return dispatcher, key
