"""
The compiled batch kernel: the plant's RK4 step for N bodies in one loop (numba).

:func:`.rigid_body.step_body`, the interpreted step of one body, is compiled here as it
is, and the loops below run it over N bodies held as "rows": C-contiguous float64 arrays
with one row per component and one column per body (omega (3, N) rad/s, the quaternion
(4, N) as rows x, y, z, w, inertia (3, N) kg m^2, torque (3, N) N m). A row is
contiguous, so the loop over bodies reads each component with unit stride and LLVM
vectorises it.

Contract: body i of a batch gets bit for bit the numbers of the interpreted step of that
body. The physics uses only ``+ - * /``, ``math.sqrt`` and the primitives of
:mod:`.primitives`; the kernels are compiled without ``fastmath`` (no reassociation, no
fused multiply-add) and with ``error_model='numpy'`` (IEEE division, no zero check),
and :func:`.primitives.hypot4` has a compiled overload here that reproduces CPython's
``math.hypot`` of four values.

This module and the other kernels' modules (:mod:`..sim.batch`, :mod:`..envs.task`,
:mod:`..control.batch`) are the only ones that import numba; nothing that steps one body
imports them.
"""

import math
import sys
from typing import NamedTuple

import llvmlite.binding
import llvmlite.ir
import numba
import numba.extending
import numpy as np

from . import limits, primitives, quaternion, rigid_body
# The compile and cache machinery, re-exported for the kernels' modules and the tools.
from .kernel_cache import (_absent, _Cache, _MODELS, _OPTIONS, _Store,  # noqa: F401
                           announce, cache_dir, cache_root, cores, describe, dispatchers,
                           entry, estimate_s, jit, PREFIX, prepare, prune, sources_digest,
                           STALE_S)

__all__ = ['Body', 'CHUNK', 'Lag', 'NO_ORIENTATION', 'announce', 'cache_dir', 'cache_root',
           'compile_signatures', 'cores', 'dispatchers', 'entry', 'jit', 'jitable',
           'normalize_rows', 'ordinary_hypot4', 'prepare', 'prune', 'rk4', 'rk4_model_rows',
           'rk4_rows', 'rk4_signature', 'signatures', 'sources_digest', 'tensor_rows']

# Bodies per chunk of a multi-step run: every step of a chunk is taken before the next
# chunk starts, so the chunk's rows stay in the core's L2 cache across steps.
CHUNK = 16384

# Process-wide LLVM settings, before anything is compiled. LLVM vectorises a loop over
# bodies only after a run-time check that written rows do not overlap read rows, and the
# models bring more rows than its default limits allow (the rotors: about 30 written rows
# against 45 read, some 1,400 checks); the inliner must inline the whole step into the
# loop, which a model's step exceeds at the default threshold.
# Neither changes a result: a vectorised loop gives the bits of the scalar one.
llvmlite.binding.set_option('quad_attitude_sim', '-runtime-memory-check-threshold=4096')
llvmlite.binding.set_option('quad_attitude_sim', '-vectorize-memory-check-threshold=4096')
llvmlite.binding.set_option('quad_attitude_sim', '-inline-threshold=100000')


# Compiling the package's plain functions -----------------------------------------------

_JITABLE = set()


def jitable(*functions):
    """
    Make plain-Python functions callable from compiled code, compiled as they are.

    Each stays an ordinary function for the interpreter; compiled code that calls it
    gets it compiled for the argument types of the call, with ``if x is None`` branches
    of None arguments removed. A kernel module names every function it compiles; a
    function named twice is registered once. Returns the first function.
    """
    for function in functions:
        if function not in _JITABLE:
            numba.extending.register_jitable(**_OPTIONS)(function)
            _JITABLE.add(function)
    return functions[0]


# The primitive that CPython and LLVM would round differently ----------------------------

_DBL_MIN = 2.2250738585072014e-308
# CPython before 3.12 takes another road for an all-subnormal vector.
_LEGACY_SUBNORMAL = sys.version_info < (3, 12)
# Veltkamp's splitter for binary64: 2^27 + 1.
_SPLITTER = 134217729.0


@numba.njit(inline='always', **_OPTIONS)
def _two_square(x):
    """Return (x * x, its exact rounding error) by Dekker's product (no FMA needed)."""
    z = x * x
    t = _SPLITTER * x
    hi = t - (t - x)
    lo = x - hi
    return z, (((hi * hi - z) + hi * lo) + lo * hi) + lo * lo


@numba.njit(inline='always', **_OPTIONS)
def _fast_two_sum(a, b):
    x = a + b
    return x, (a - x) + b


@numba.extending.intrinsic
def _bits_of(typingctx, x):
    """Reinterpret a float64 as its int64 bit pattern (one LLVM bitcast, vectorisable)."""
    if x != numba.types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvmlite.ir.IntType(64))
    return numba.types.int64(numba.types.float64), codegen


@numba.extending.intrinsic
def _float_of(typingctx, x):
    """Reinterpret an int64 bit pattern as a float64."""
    if x != numba.types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvmlite.ir.DoubleType())
    return numba.types.float64(numba.types.int64), codegen


@numba.njit(inline='always', **_OPTIONS)
def norm4_scaled(ax, ay, az, aw, scale):
    """Return CPython's vector_norm of 4 magnitudes, scaled by 2^-e, e = frexp(largest)[1]."""
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for a in (ax, ay, az, aw):
        hi, lo = _two_square(a * scale)
        csum, carry = _fast_two_sum(csum, hi)
        frac1 += lo
        frac2 += carry
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_square(h)
    csum, carry = _fast_two_sum(csum, -hi)
    frac1 += -lo
    frac2 += carry
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@numba.extending.overload(primitives.hypot4, jit_options=_OPTIONS)
def _hypot4(x, y, z, w):
    """
    Compile math.hypot(x, y, z, w) bit for bit, for every input.

    CPython's vector_norm for 4 values: scaled by a power of two so the largest
    |component| is in [0.5, 1), squared exactly, summed with compensation from
    1.0, then one differential correction of the square root (correctly rounded
    in practice, CPython's own claim); all-subnormal inputs as the running
    CPython handles them (3.10 and 3.11 divide by the largest instead).
    """
    def norm4(x, y, z, w):
        ax, ay, az, aw = abs(x), abs(y), abs(z), abs(w)
        largest = 0.0
        found_nan = False
        for a in (ax, ay, az, aw):
            found_nan |= a != a
            if a > largest:
                largest = a
        if largest == math.inf:
            return largest
        if found_nan:
            return math.nan
        if largest == 0.0:
            return largest
        exponent = math.frexp(largest)[1]
        if exponent >= -1023:
            return norm4_scaled(ax, ay, az, aw, math.ldexp(1.0, -exponent))
        if _LEGACY_SUBNORMAL:
            csum, frac = 1.0, 0.0
            for a in (ax, ay, az, aw):
                a = a / largest
                a = a * a
                before = csum
                csum += a
                frac += (before - csum) + a
            return largest * math.sqrt(csum - 1.0 + frac)
        # Scaling by 2^-exponent would overflow: lift the subnormals to normals first.
        ax, ay, az, aw = ax / _DBL_MIN, ay / _DBL_MIN, az / _DBL_MIN, aw / _DBL_MIN
        largest = largest / _DBL_MIN
        return _DBL_MIN * norm4_scaled(ax, ay, az, aw,
                                       math.ldexp(1.0, -math.frexp(largest)[1]))
    return norm4


@numba.njit(inline='always', **_OPTIONS)
def ordinary_scale(ax, ay, az, aw):
    """
    Return (2^-frexp(largest)[1], True) for magnitudes far from under- and overflow.

    Computed from the bits, without a call, so the loop over bodies vectorises;
    (1.0, False) for anything else (zero, subnormal, huge, NaN, infinite), which
    the exact scalar path then takes.
    """
    largest = max(max(ax, ay), max(az, aw))
    biased = (_bits_of(largest) >> 52) & 0x7FF
    ordinary = ((ax == ax) & (ay == ay) & (az == az) & (aw == aw)
                & (biased >= 64) & (biased <= 1980))
    if ordinary:
        return _float_of((2045 - biased) << 52), True
    return 1.0, False


@numba.njit(inline='always', **_OPTIONS)
def ordinary_hypot4(x, y, z, w):
    """
    Return (hypot4(x, y, z, w), True) for ordinary magnitudes, else (a placeholder, False).

    The branch-free part of :func:`.primitives.hypot4`'s overload, so a loop over bodies
    vectorises; a caller takes the exact compiled hypot4 for the rare False.
    """
    ax, ay, az, aw = abs(x), abs(y), abs(z), abs(w)
    scale, ordinary = ordinary_scale(ax, ay, az, aw)
    return norm4_scaled(ax, ay, az, aw, scale), ordinary


jitable(rigid_body.step_body, rigid_body.euler_rates, rigid_body.energy, rigid_body.momentum,
        rigid_body.rotor_rates, rigid_body.rotor_torque, rigid_body._stage_rotors,
        rigid_body._advance4,
        quaternion.rate, quaternion.normalize, quaternion.multiply, quaternion.conjugate,
        quaternion.error_vector, quaternion.shortest, quaternion.rotation_scale,
        quaternion.rotation_vector, quaternion.rotate,
        quaternion.rotate_inverse)


@numba.njit(inline='always', **_OPTIONS)
def normalize_chunk(q, first, last):
    """
    Normalise the quaternions of bodies first..last of rows q (4, N) in place.

    Each exactly :func:`.quaternion.normalize`; vectorised for ordinary magnitudes, the
    rest (zero, subnormal, huge, NaN) through the exact compiled hypot4.
    """
    rare = 0
    for k in range(first, last):
        i = numba.uint64(k)
        qx, qy, qz, qw = q[0, i], q[1, i], q[2, i], q[3, i]
        ax, ay, az, aw = abs(qx), abs(qy), abs(qz), abs(qw)
        scale, ordinary = ordinary_scale(ax, ay, az, aw)
        norm = norm4_scaled(ax, ay, az, aw, scale)
        if ordinary:
            q[0, i], q[1, i], q[2, i], q[3, i] = qx / norm, qy / norm, qz / norm, qw / norm
        else:
            rare += 1
    if rare:
        for i in range(first, last):
            qx, qy, qz, qw = q[0, i], q[1, i], q[2, i], q[3, i]
            if not ordinary_scale(abs(qx), abs(qy), abs(qz), abs(qw))[1]:
                q[0, i], q[1, i], q[2, i], q[3, i] = quaternion.normalize(qx, qy, qz, qw)


@jit
def normalize_rows(q):
    """Normalise quaternions (4, N) in place, each exactly as quaternion.normalize."""
    normalize_chunk(q, 0, q.shape[1])


# Reading a body's arguments of step_body from rows ---------------------------------------
#
# A reader whose rows are None gives None, the step's argument for a model that is off.
# Each has two compiled bodies, chosen by the rows' type when the kernel is compiled (an
# overload), so that no value is None on some paths only; they are kernel plumbing with
# no interpreted use.


def row3(rows, i):
    """Return column i of (3, N) rows as 3 floats."""
    return (rows[0, i], rows[1, i], rows[2, i])


def row4(rows, i):
    """Return column i of (4, N) rows as 4 floats (the rotors' values, rotors 1 to 4)."""
    return (rows[0, i], rows[1, i], rows[2, i], rows[3, i])


def mixer_of(mixer, i):
    """Return body i's rotor mixer (b_x, b_y, b_z), 4 values each, from (12, N) rows."""
    return ((mixer[0, i], mixer[1, i], mixer[2, i], mixer[3, i]),
            (mixer[4, i], mixer[5, i], mixer[6, i], mixer[7, i]),
            (mixer[8, i], mixer[9, i], mixer[10, i], mixer[11, i]))


def principal_of(inertia, i):
    """Return body i's principal model (jx, jy, jz, cx, cy, cz) from inertia rows (3, N)."""
    jx, jy, jz = inertia[0, i], inertia[1, i], inertia[2, i]
    return (jx, jy, jz, jy - jz, jz - jx, jx - jy)


def quaternion_of(q, i):
    """Return body i's quaternion from rows q (4, N), or None when q is None."""


@numba.extending.overload(quaternion_of, jit_options=_OPTIONS)
def _quaternion_of(q, i):
    if _absent(q):
        return lambda q, i: None
    return lambda q, i: (q[0, i], q[1, i], q[2, i], q[3, i])


def tensor_of(inertia, tensor, i):
    """
    Return body i's InertiaTensor fields, or None for principal axes (tensor None).

    tensor: (9, N) rows [J_xy, J_xz, J_yz, d_x, d_y, d_z, l_yx, l_zx, l_zy] (the fields
    after the diagonal, which inertia (3, N) holds).
    """


@numba.extending.overload(tensor_of, jit_options=_OPTIONS)
def _tensor_of(inertia, tensor, i):
    if _absent(tensor):
        return lambda inertia, tensor, i: None

    def read(inertia, tensor, i):
        return (inertia[0, i], inertia[1, i], inertia[2, i], tensor[0, i], tensor[1, i],
                tensor[2, i], tensor[3, i], tensor[4, i], tensor[5, i], tensor[6, i],
                tensor[7, i], tensor[8, i])
    return read


def lag_of(actuator, time_constant, disturbance, i):
    """Return body i's lag argument of step_body (tau_a, T, d), or None (actuator None)."""


@numba.extending.overload(lag_of, jit_options=_OPTIONS)
def _lag_of(actuator, time_constant, disturbance, i):
    if _absent(actuator):
        return lambda actuator, time_constant, disturbance, i: None
    if _absent(disturbance):
        return lambda actuator, time_constant, disturbance, i: (
            actuator[0, i], actuator[1, i], actuator[2, i], time_constant[i], 0.0, 0.0, 0.0)
    return lambda actuator, time_constant, disturbance, i: (
        actuator[0, i], actuator[1, i], actuator[2, i], time_constant[i], disturbance[0, i],
        disturbance[1, i], disturbance[2, i])


def state_of(rows, i):
    """Return column i of (3, N) rows as 3 floats, or None when rows is None."""


@numba.extending.overload(state_of, jit_options=_OPTIONS)
def _state_of(rows, i):
    if _absent(rows):
        return lambda rows, i: None
    return lambda rows, i: (rows[0, i], rows[1, i], rows[2, i])


def stage_torque(torque, actuator, disturbance, i):
    """Return body i's command at a stage (N m); without the lag a disturbance adds to it."""
    if actuator is None:
        if disturbance is not None:
            return (torque[0, i] + disturbance[0, i], torque[1, i] + disturbance[1, i],
                    torque[2, i] + disturbance[2, i])
    return (torque[0, i], torque[1, i], torque[2, i])


def store_quaternion(q, i, value):
    """Write body i's quaternion into rows q, if there is an attitude."""
    if q is not None:
        q[0, i], q[1, i], q[2, i], q[3, i] = value


def store_lag(actuator, i, lag):
    """Write body i's applied torque tau_a (lag's first 3 values) into rows actuator, if any."""
    if actuator is not None:
        actuator[0, i], actuator[1, i], actuator[2, i] = lag[0], lag[1], lag[2]


def save_state(saved, omega, q, actuator, i):
    """Keep body i's omega, q and tau_a (if any) in rows 0 to 9 of saved (restore_state)."""
    saved[0, i], saved[1, i], saved[2, i] = omega[0, i], omega[1, i], omega[2, i]
    saved[3, i], saved[4, i], saved[5, i], saved[6, i] = q[0, i], q[1, i], q[2, i], q[3, i]
    if actuator is not None:
        saved[7, i], saved[8, i], saved[9, i] = actuator[0, i], actuator[1, i], actuator[2, i]


def restore_state(saved, omega, q, actuator, i):
    """Put back body i's omega, q and tau_a (if any) kept by save_state."""
    omega[0, i], omega[1, i], omega[2, i] = saved[0, i], saved[1, i], saved[2, i]
    q[0, i], q[1, i], q[2, i], q[3, i] = saved[3, i], saved[4, i], saved[5, i], saved[6, i]
    if actuator is not None:
        actuator[0, i], actuator[1, i], actuator[2, i] = saved[7, i], saved[8, i], saved[9, i]


def normalize_after(q, first, last):
    """Renormalise the chunk's quaternions, if there is an attitude."""
    if q is not None:
        normalize_chunk(q, first, last)


jitable(row3, row4, mixer_of, principal_of, stage_torque, store_quaternion, store_lag,
        save_state, restore_state, normalize_after, limits.clip)


# The RK4 loop over bodies ----------------------------------------------------------------

def _chunk(body, torques, h, limit, tensor, lag, first, last):
    """
    Take one RK4 step of bodies first..last in place, rates clamped to +-limit.

    body: the rows (omega, q or None for no attitude, inertia); torques: the rows at t,
    t + h/2 and t + h; limit: 3 floats (rad/s); lag: (actuator, time_constant,
    disturbance), each None when off (:func:`rk4_model_rows`).
    """
    omega, q, inertia = body
    t1, t2, t4 = torques
    lx, ly, lz = limit
    actuator, time_constant, disturbance = lag
    for k in range(first, last):
        i = numba.uint64(k)
        new_omega, new_q, new_lag, _ = rigid_body.step_body(
            row3(omega, i), quaternion_of(q, i), (stage_torque(t1, actuator, disturbance, i),
                                                  stage_torque(t2, actuator, disturbance, i),
                                                  stage_torque(t4, actuator, disturbance, i)),
            h, principal_of(inertia, i), tensor_of(inertia, tensor, i),
            lag_of(actuator, time_constant, disturbance, i), None)
        omega[0, i] = limits.clip(new_omega[0], lx)
        omega[1, i] = limits.clip(new_omega[1], ly)
        omega[2, i] = limits.clip(new_omega[2], lz)
        store_quaternion(q, i, new_q)
        store_lag(actuator, i, new_lag)
    normalize_after(q, first, last)


def record_rows(record, rows, k, first, last):
    """Write rows (3, N) of bodies first..last into record[k + 1], if kept."""
    if record is not None and record.shape[0] > 0:
        for j in range(first, last):
            i = numba.uint64(j)
            record[k + 1, i, 0] = rows[0, i]
            record[k + 1, i, 1] = rows[1, i]
            record[k + 1, i, 2] = rows[2, i]


jitable(_chunk, record_rows)


def _loop(body, torques, h, steps, records, tensor, lag):
    """
    Run rk4_rows and rk4_model_rows: chunks of bodies, every step of a chunk at once.

    body: (omega, inertia, orientation, limit); records: (record, actuator_record); the
    rest as :func:`_chunk` takes them.
    """
    omega, inertia, orientation, limit = body
    record, actuator_record = records
    actuator = lag[0]
    n = omega.shape[1]
    attitude = orientation.shape[1] == n and n > 0
    bound = (limit[0], limit[1], limit[2])
    for first in range(0, n, CHUNK):
        last = min(first + CHUNK, n)
        for k in range(steps):
            if attitude:
                _chunk((omega, orientation, inertia), torques, h, bound, tensor, lag, first,
                       last)
            else:
                _chunk((omega, None, inertia), torques, h, bound, tensor, lag, first, last)
            record_rows(record, omega, k, first, last)
            record_rows(actuator_record, actuator, k, first, last)


jitable(_loop)


class Body(NamedTuple):
    """
    N bodies for :func:`rk4`: the state (rows, advanced in place) and its plant.

    The raw kernels take the same 4 fields as a plain tuple (a plain tuple of arrays
    is the quicker argument to pass), orientation and limit then arrays.
    """

    omega: np.ndarray               # (3, N) rad/s, overwritten with the result
    inertia: np.ndarray             # (3, N) kg m^2, the principal moments (or the diagonal)
    orientation: np.ndarray = None  # (4, N) [x, y, z, w], or a (4, 0) array: no attitude
    limit: np.ndarray = None        # (3,) rad/s, the per-axis clamp (np.inf: none)


class Lag(NamedTuple):
    """
    The actuator lag of N bodies for :func:`rk4` (a model: None when off), with its record.

    The raw kernels take the same 3 fields as a plain tuple, all arrays.
    """

    actuator: np.ndarray            # (3, N) N m, tau_a, advanced in place
    time_constant: np.ndarray       # (N,) s, each > 0 (for rk4 also one number)
    record: np.ndarray = None       # as rk4_rows' record, for tau_a (rk4: None, not kept)


@jit
def rk4_rows(body, torques, h, steps, record):
    """
    Advance N bodies by steps RK4 steps of h seconds, in place: the ideal plant.

    body: (omega, inertia, orientation, limit), a plain tuple of arrays (the fields of a
    :class:`Body`): omega (3, N) rad/s, overwritten with the result;
    inertia (3, N) principal moments, kg m^2; orientation (4, N) quaternions
    [x, y, z, w] advanced in the same RK4 stages and renormalised after every step, or a
    (4, 0) array for no attitude; limit (3,) rad/s, the per-axis rate clamp after every
    step (np.inf for none: the same bits as no clamp). torques: (torque_start,
    torque_mid, torque_end), (3, N) N m each at t, t + h/2, t + h of every step; one
    array three times is a zero-order hold (held for all steps). record: a
    (steps + 1, N, 3) array whose rows 1..steps receive omega after each step (row 0 is
    the caller's), or a (0, N, 3) array to keep only the final state. No checks: a wrong
    shape reads or writes out of bounds (:func:`rk4` checks).
    """
    _loop(body, torques, h, steps, (record, None), None, (None, None, None))


@jit
def rk4_model_rows(body, torques, h, steps, record, tensor, lag, disturbance):
    """
    Advance N bodies by steps RK4 steps of h seconds, in place, with the fidelity models.

    The arguments of :func:`rk4_rows`, then the models, each None for off:

    * tensor: (9, N) rows of each body's full inertia tensor and its factor, the
      fields of :class:`.rigid_body.InertiaTensor` after the diagonal (inertia then
      holds the diagonal); made by :func:`tensor_rows`;
    * lag: (actuator, time_constant, record), a plain tuple (the fields of a
      :class:`Lag`): the applied torque tau_a (3, N) in N m, advanced in place, T (N,) in
      s, each > 0, and the record of tau_a (as record; a (0, N, 3) array keeps none); the
      torque rows are then the saturated command, and disturbance
      (3, N) N m is the unlagged torque beside it (None: zero);
    * disturbance without the lag: added to the torque at every stage.

    With every model None it is exactly :func:`rk4_rows`.
    """
    if lag is None:
        _loop(body, torques, h, steps, (record, None), tensor, (None, None, disturbance))
    else:
        actuator, time_constant, lag_record = lag
        _loop(body, torques, h, steps, (record, lag_record), tensor,
              (actuator, time_constant, disturbance))


# The checked entry point -----------------------------------------------------------------

def _checked(name, array, rows, n, dtype=np.float64):
    if not isinstance(array, np.ndarray) or array.dtype != dtype or array.ndim != 2:
        raise ValueError(f'{name} must be a 2-D {np.dtype(dtype).name} numpy array')
    if array.shape != (rows, n):
        raise ValueError(f'{name} must have shape ({rows}, {n}), got {array.shape}')
    if not array.flags.c_contiguous or not array.flags.writeable:
        raise ValueError(f'{name} must be C-contiguous and writable')
    return array


def _time_constants(value, n):
    """Return T (s) as the (N,) row of rk4_model_rows, each finite and > 0, or raise one line."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        row = value
        if row.dtype != np.float64 or row.shape != (n,) or not row.flags.c_contiguous:
            raise ValueError(f'time_constant must be a number or a C-contiguous float64 array '
                             f'of shape ({n},) in s')
    else:
        try:
            row = np.full(n, float(value))
        except (TypeError, ValueError):
            raise ValueError(f'time_constant must be a number or a C-contiguous float64 array '
                             f'of shape ({n},) in s') from None
    if not np.all(np.isfinite(row) & (row > 0.0)):
        raise ValueError('time_constant must be finite and > 0 s for every body')
    return row


def _checked_record(name, record, steps, n):
    if record is None:
        return np.empty((0, n, 3))
    if (not isinstance(record, np.ndarray) or record.dtype != np.float64
            or record.shape != (steps + 1, n, 3) or not record.flags.c_contiguous
            or not record.flags.writeable):
        raise ValueError(f'{name} must be a writable C-contiguous float64 array of shape '
                         f'({steps + 1}, {n}, 3)')
    return record


# The orientation rows of a batch without attitude.
NO_ORIENTATION = np.empty((4, 0))


def rk4(body, torque, h, steps=1, record=None, tensor=None, lag=None, disturbance=None):
    """
    Check the rows and run :func:`rk4_rows`; the entry point for code holding its own rows.

    The raw kernels read and write by index without bounds checks; this refuses
    anything but their layout with one ValueError line. body: a :class:`Body`, whose
    orientation defaults to none and limit (3 values, rad/s) to no clamp. torque: the
    (3, N) rows held over every step (a zero-order hold), or (torque_start, torque_mid,
    torque_end), the rows at t, t + h/2 and t + h (either of the last two None: the
    first). record defaults to none. The models as in :func:`rk4_model_rows`, with the
    lag's time_constant a number for all bodies or an (N,) row, each finite and > 0,
    and its record None for none; with the lag, no disturbance is a zero one. Returns
    omega (advanced in place).
    """
    omega, inertia, orientation, limit = body
    if not isinstance(omega, np.ndarray) or omega.ndim != 2:
        raise ValueError('omega must be a 2-D float64 numpy array of shape (3, N)')
    n = omega.shape[1]
    _checked('omega', omega, 3, n)
    _checked('inertia', inertia, 3, n)
    torque_start, torque_mid, torque_end = (torque if isinstance(torque, tuple)
                                            else (torque, None, None))
    _checked('torque_start', torque_start, 3, n)
    mid = torque_start if torque_mid is None else _checked('torque_mid', torque_mid, 3, n)
    end = torque_start if torque_end is None else _checked('torque_end', torque_end, 3, n)
    q = NO_ORIENTATION
    if orientation is not None:
        q = _checked('orientation', orientation, 4, n)
    bound = np.full(3, np.inf) if limit is None else np.array(limit, dtype=float)
    if bound.shape != (3,):
        raise ValueError(f'limit must be 3 values (rad/s), got shape {bound.shape}')
    steps = int(steps)
    if steps < 0:
        raise ValueError(f'steps must be >= 0, got {steps}')
    record = _checked_record('record', record, steps, n)
    if tensor is not None:
        _checked('tensor', tensor, 9, n)
    if disturbance is not None:
        _checked('disturbance', disturbance, 3, n)
    rows = (omega, inertia, q, bound)
    torques = (torque_start, mid, end)
    actuator, time_constant, actuator_record = (None, None, None) if lag is None else lag
    if actuator is None:
        if time_constant is not None or actuator_record is not None:
            raise ValueError('time_constant and actuator_record need actuator (the lag state)')
        if tensor is None and disturbance is None:
            rk4_rows(rows, torques, float(h), steps, record)
        else:
            rk4_model_rows(rows, torques, float(h), steps, record, tensor, None, disturbance)
        return omega
    _checked('actuator', actuator, 3, n)
    if time_constant is None:
        raise ValueError('actuator (the lag state) needs time_constant (s)')
    lag = (actuator, _time_constants(time_constant, n),
           _checked_record('actuator_record', actuator_record, steps, n))
    rk4_model_rows(rows, torques, float(h), steps, record, tensor, lag,
                   np.zeros((3, n)) if disturbance is None else disturbance)
    return omega


def tensor_rows(inertia, products):
    """
    Return the (9, N) tensor rows of :func:`rk4_model_rows` for N bodies' full tensors.

    inertia: (3, N) rows of the diagonal [J_xx, J_yy, J_zz], products: (3, N) rows
    of [J_xy, J_xz, J_yz], both kg m^2 (either may be 3 values for all). Each body
    is factorised as :meth:`.rigid_body.InertiaTensor.of` does it; ValueError names the
    first body whose tensor is not positive definite.
    """
    diagonal = np.asarray(inertia, dtype=float)
    off = np.asarray(products, dtype=float)
    model = rigid_body.InertiaTensor.batch(diagonal.T, off.T)
    return np.array(np.broadcast_arrays(*model[3:]))


# The signatures the package uses -----------------------------------------------------------

def rk4_signature(tensor=False, lag=False):
    """
    Return (kernel, arguments) of the batch RK4 step with these models, for :func:`prepare`.

    :func:`rk4_rows` for neither (the ideal plant; with or without an attitude: one
    signature), else :func:`rk4_model_rows` with the full tensor and/or the lag (the
    lag comes with its disturbance rows).
    """
    omega, inertia, q = np.zeros((3, 1)), np.ones((3, 1)), np.zeros((4, 1))
    q[3] = 1.0
    zero, nothing, inf = np.zeros((3, 1)), np.empty((0, 1, 3)), np.full(3, np.inf)
    start = ((omega, inertia, q, inf), (zero, zero, zero), 0.01, 1, nothing)
    if not tensor and not lag:
        return rk4_rows, start
    rows = np.zeros((9, 1))
    rows[3:6] = 1.0
    models = ((rows if tensor else None,) + (((zero, np.ones(1), nothing), zero) if lag
                                             else (None, None)))
    return rk4_model_rows, start + models


def signatures():
    """
    Return (kernel, arguments) of each signature of this module's kernels the package uses.

    The ideal plant, the full tensor with the lag, the lag, the tensor, and the
    normalisation: 5 signatures (:func:`prepare`).
    """
    q = np.zeros((4, 1))
    q[3] = 1.0
    return [rk4_signature(), rk4_signature(True, True), rk4_signature(False, True),
            rk4_signature(True, False), (normalize_rows, (q,))]


def compile_signatures(progress=False):
    """Compile (or load) every signature of this module's kernels that the package uses."""
    return prepare(signatures(), progress=progress)
