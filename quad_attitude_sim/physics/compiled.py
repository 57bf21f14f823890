"""
The compiled batch kernel: classical RK4 for N rigid bodies as one fused loop (numba).

This is the only module of the package that imports numba. :mod:`.rigid_body` imports it
lazily, on the first batch call, so that code which never runs a batch (the
attitude_sim node above all) never loads numba.

Layout: every per-body quantity is a C-contiguous float64 array with one row per
component and one column per body ("rows"): omega (3, N) in rad/s, the
quaternion (4, N) as rows x, y, z, w, inertia (3, N) in kg m^2, torque (3, N) in
N m. A row is contiguous, so the loop over bodies reads each component with unit
stride and LLVM vectorises it.

Bits: the arithmetic per body is that of the single-body plain-float path of
:mod:`.rigid_body` (``_rk4``, ``rk4_step``, ``rk4_step_attitude``, ``clamp``, and with the
fidelity models ``rk4_step_model`` and ``rk4_step_lagged``), the same IEEE operations
in the same order. The functions are compiled with ``error_model='numpy'`` (a division
is the IEEE division, no zero check, which lets the loop vectorise) and without
``fastmath``, so LLVM neither reassociates nor contracts a multiply and an add into an
FMA: every result rounds as in CPython, and a batch gives bit for bit the numbers of N
single-body runs (tests compare them). The quaternion's renormalisation reproduces
CPython's ``math.hypot`` of four values (the correctly rounded vector norm of
``Modules/mathmodule.c``, with Dekker's exact product in place of ``fma``), so it too
is bit-identical: a vectorised form for the ordinary magnitudes (its power-of-two
scale taken from the bits), and the exact scalar form for the rest (zero, subnormal,
huge, NaN, inf).

The fidelity models are optional row arguments of the one RK4 loop (:func:`_chunk`,
:func:`_step_body`), each None for off (:func:`rk4_model_rows`,
:func:`attitude_task_step_models`):

* ``tensor`` (9, N): the full inertia tensor, rows [J_xy, J_xz, J_yz, d_x, d_y, d_z,
  l_yx, l_zx, l_zy] (kg m^2; the LDL^T factor's pivots in kg m^2 and multipliers,
  dimensionless): the fields of :class:`.rigid_body.InertiaTensor` after its diagonal,
  which ``inertia`` (3, N) then holds. Made by :func:`tensor_rows`, per body or for one
  tensor shared by all; each stage solves against the factor (``_tensor_rhs``).
* ``actuator`` (3, N) with ``time_constant`` (N,): the applied torque tau_a in N m, a
  state advanced in place in the same RK4 stages, tau_a' = (tau_sat - tau_a) / T with T
  in s; the torque rows are then tau_sat, the saturated command, and ``disturbance``
  (3, N) N m the unlagged torque beside it (None: zero, as Simulator.step adds a zero
  disturbance); ``actuator_record`` receives tau_a after each step as ``record`` omega.
* ``disturbance`` without the lag: added to the torque at every stage.

Each model helper has one implementation per case, chosen by numba from the argument's
type when the caller is compiled (an overload on None): the loop has no run-time branch
per model, each combination is a signature of its own, compiled on first use and
cached, and with every model off the loop is the ideal plant's arithmetic alone, the
code path it had before the models (the benchmark compares). LLVM checks at run time
that written rows do not overlap read rows before it runs a loop vectorised; the
models bring more rows than its default limits allow, so this module raises those two
limits (``-runtime-memory-check-threshold``, ``-vectorize-memory-check-threshold``) for
the process when it is imported. That changes which loops vectorise, never a result.

Entry points, for code holding N vehicles as rows (the Gymnasium vector env, a fleet
node):

* :func:`rk4_rows` (the ideal plant, its signature of before the models) and
  :func:`rk4_model_rows` (its arguments, then every model's, None for off): the raw
  kernel, no checks (a wrong shape reads or writes out of bounds); the two are one
  loop (:func:`_rk4_loop`, inlined), two entry points so that a call without models
  pays no dispatch for their arguments (numba's dispatcher costs about 70 ns an
  argument);
* :func:`rk4`: the same with every row's shape, dtype and layout checked, one
  ValueError line otherwise, and a number accepted for ``time_constant``;
* :func:`tensor_rows`: the (9, N) rows of N tensors, factorised as
  ``InertiaTensor.of`` does it;
* :class:`.batch.BatchPlant`: N Simulators' plant step (saturation, disturbance, the
  models, clamp, divergence hold, acceleration and energy) around :func:`rk4_rows`,
  bit for bit.

Cache: ``cache=True``. numba stores the machine code beside this file, in
``__pycache__`` of the installed package, and when that is not writable (a
read-only install tree) in its user-wide cache directory,
``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``; ``NUMBA_CACHE_DIR`` overrides
both. :func:`cache_dir` says which is in use. The first call ever compiles (several
seconds for all of them, :func:`compile_all`; about a minute more for every
signature of the models, ``compile_all(models=True)``); later processes load the
cached code.

Besides the RK4 (:func:`rk4_rows`, :func:`normalize_rows`) the module holds the
per-vehicle arithmetic of the learning task (:func:`attitude_task_step`,
:func:`attitude_task_observe`), which drives the same RK4 in the same compiled call,
so that the Gymnasium vector env takes one call per step, with the models too.
"""

import math
import sys
import time

import llvmlite.binding
import llvmlite.ir
import numba
import numba.extending
import numpy as np

from . import rigid_body
from .rigid_body import _CHUNK

__all__ = ['CHUNK', 'attitude_task_observe', 'attitude_task_step', 'attitude_task_step_models',
           'cache_dir', 'compile_all', 'normalize_rows', 'rk4', 'rk4_model_rows', 'rk4_rows',
           'tensor_rows']

# Bodies per chunk of a multi-step run: every step of a chunk is taken before the next
# chunk starts, so the chunk's rows (omega, quaternion, inertia, torque: up to 16 rows of
# 8 bytes) stay in the core's L2 cache across steps instead of streaming from memory.
# Its one home is dynamics, which names it without loading numba.
CHUNK = _CHUNK

# Loops index with unsigned integers: a signed index carries numba's negative-index
# wrap-around, which LLVM cannot rule out for a loop not starting at 0, and which then
# keeps it from vectorising (measured 3x slower).
# No fastmath (no reassociation, no FMA contraction): CPython's rounding, bit for bit.
# error_model='numpy': IEEE division without a zero check, so the loops vectorise.
_JIT = {'cache': True, 'error_model': 'numpy', 'nogil': True}

# LLVM vectorises a loop over bodies only when it can check at run time, before the
# loop, that the rows written do not overlap the rows read; each row is a pointer of its
# own (the row stride is a run-time value), and a fidelity model brings 7 to 16 more
# rows, so the ideal plant's loops fit LLVM's default limits (8 pointer groups, 128
# checks) and the models' loops do not. Raised for the process here, before anything is
# compiled: the checks run once per call and chunk, not per body, and a vectorised loop
# gives the bits of the scalar one (no reduction, no fastmath), so nothing else changes.
llvmlite.binding.set_option('quad_attitude_sim', '-runtime-memory-check-threshold=1024')
llvmlite.binding.set_option('quad_attitude_sim', '-vectorize-memory-check-threshold=1024')

_DBL_MIN = 2.2250738585072014e-308
# CPython before 3.12 takes another road for an all-subnormal vector.
_LEGACY_SUBNORMAL = sys.version_info < (3, 12)
# Veltkamp's splitter for binary64: 2^27 + 1.
_SPLITTER = 134217729.0


@numba.njit(inline='always', **_JIT)
def _quaternion_rate(qx, qy, qz, qw, wx, wy, wz):
    """Return q' = 0.5 q (x) (0, omega), q = [x, y, z, w], omega in the body frame."""
    return (0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            -0.5 * (qx * wx + qy * wy + qz * wz))


@numba.njit(inline='always', **_JIT)
def _two_square(x):
    """Return (x * x, its exact rounding error) by Dekker's product (no FMA needed)."""
    z = x * x
    t = _SPLITTER * x
    hi = t - (t - x)
    lo = x - hi
    return z, (((hi * hi - z) + hi * lo) + lo * hi) + lo * lo


@numba.njit(inline='always', **_JIT)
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


@numba.njit(inline='always', **_JIT)
def _norm4_scaled(ax, ay, az, aw, scale):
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


@numba.njit(**_JIT)
def _norm4(x, y, z, w):
    """
    Return math.hypot(x, y, z, w), bit for bit, for every input.

    CPython's vector_norm for 4 values: scaled by a power of two so the largest
    |component| is in [0.5, 1), squared exactly, summed with compensation from
    1.0, then one differential correction of the square root (correctly rounded
    in practice, CPython's own claim); all-subnormal inputs as the running
    CPython handles them (3.10 and 3.11 divide by the largest instead).
    """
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
        return _norm4_scaled(ax, ay, az, aw, math.ldexp(1.0, -exponent))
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
    return _DBL_MIN * _norm4_scaled(ax, ay, az, aw, math.ldexp(1.0, -math.frexp(largest)[1]))


@numba.njit(inline='always', **_JIT)
def _normalize(qx, qy, qz, qw):
    """Return q scaled to unit length, NaNs when zero or not finite (dynamics' rule)."""
    norm = _norm4(qx, qy, qz, qw)
    if not 0.0 < norm < math.inf:
        return math.nan, math.nan, math.nan, math.nan
    return qx / norm, qy / norm, qz / norm, qw / norm


@numba.njit(inline='always', **_JIT)
def _ordinary_scale(ax, ay, az, aw):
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


@numba.njit(inline='always', **_JIT)
def _normalize_chunk(q, first, last):
    """Normalise the quaternions of bodies first..last in place, bit for bit; vectorised."""
    rare = 0
    for k in range(first, last):
        i = numba.uint64(k)
        qx, qy, qz, qw = q[0, i], q[1, i], q[2, i], q[3, i]
        ax, ay, az, aw = abs(qx), abs(qy), abs(qz), abs(qw)
        scale, ordinary = _ordinary_scale(ax, ay, az, aw)
        norm = _norm4_scaled(ax, ay, az, aw, scale)
        if ordinary:
            q[0, i], q[1, i], q[2, i], q[3, i] = qx / norm, qy / norm, qz / norm, qw / norm
        else:
            rare += 1
    if rare:
        for i in range(first, last):
            qx, qy, qz, qw = q[0, i], q[1, i], q[2, i], q[3, i]
            if not _ordinary_scale(abs(qx), abs(qy), abs(qz), abs(qw))[1]:
                q[0, i], q[1, i], q[2, i], q[3, i] = _normalize(qx, qy, qz, qw)


@numba.njit(inline='always', **_JIT)
def _clip(value, bound):
    # Comparisons keep NaN as NaN; an infinite bound is no clamp, bit for bit.
    if value > bound:
        return bound
    if value < -bound:
        return -bound
    return value


@numba.njit(**_JIT)
def normalize_rows(q):
    """Normalise quaternions (4, N) in place, each exactly as rigid_body.normalize_quaternion."""
    _normalize_chunk(q, 0, q.shape[1])


# The fidelity models, chosen when the kernel is compiled --------------------------------
#
# A model is an optional row argument: None (or omitted) leaves it out. Each helper below
# has one implementation per case, picked by numba from the argument's type when the
# caller is compiled (an overload), so the per-body loop has no run-time branch for a
# model, still vectorises, and with every model absent compiles to the ideal plant's
# arithmetic alone. The helpers are inlined into the one loop of _chunk.

_INLINE = {'error_model': 'numpy', 'nogil': True}


def _absent(value):
    return isinstance(value, (numba.types.NoneType, numba.types.Omitted))


def _body_model(inertia, tensor, i):
    """Return body i's inertia model: (jx, jy, jz, cx, cy, cz), or the tensor's 12 values."""


@numba.extending.overload(_body_model, inline='always', jit_options=_INLINE)
def _body_model_cases(inertia, tensor, i):
    if _absent(tensor):
        def principal(inertia, tensor, i):
            jx, jy, jz = inertia[0, i], inertia[1, i], inertia[2, i]
            return jx, jy, jz, jy - jz, jz - jx, jx - jy
        return principal

    def full(inertia, tensor, i):
        # The fields of rigid_body.InertiaTensor in their order: the diagonal from inertia,
        # then tensor's rows jxy, jxz, jyz, dx, dy, dz, lyx, lzx, lzy.
        return (inertia[0, i], inertia[1, i], inertia[2, i], tensor[0, i], tensor[1, i],
                tensor[2, i], tensor[3, i], tensor[4, i], tensor[5, i], tensor[6, i],
                tensor[7, i], tensor[8, i])
    return full


def _rate(wx, wy, wz, tx, ty, tz, m, tensor):
    """Return omega' (rad/s^2) of body model m under torque t: Euler's equations."""


@numba.extending.overload(_rate, inline='always', jit_options=_INLINE)
def _rate_cases(wx, wy, wz, tx, ty, tz, m, tensor):
    if _absent(tensor):
        def principal(wx, wy, wz, tx, ty, tz, m, tensor):
            # rigid_body._principal_rhs (the study's equation 1, _rk4's stage).
            jx, jy, jz, cx, cy, cz = m
            return ((tx + cx * wy * wz) / jx,
                    (ty + cy * wz * wx) / jy,
                    (tz + cz * wx * wy) / jz)
        return principal

    def full(wx, wy, wz, tx, ty, tz, m, tensor):
        # rigid_body._tensor_rhs, in its order: h = J omega, r = tau - omega x h, then the
        # solve against the LDL^T factor.
        jxx, jyy, jzz, jxy, jxz, jyz, dx, dy, dz, lyx, lzx, lzy = m
        hx = jxx * wx + jxy * wy + jxz * wz
        hy = jxy * wx + jyy * wy + jyz * wz
        hz = jxz * wx + jyz * wy + jzz * wz
        rx = tx - (wy * hz - wz * hy)
        ry = ty - (wz * hx - wx * hz)
        rz = tz - (wx * hy - wy * hx)
        ry = ry - lyx * rx
        rz = rz - lzx * rx - lzy * ry
        az = rz / dz
        ay = ry / dy - lzy * az
        ax = rx / dx - lyx * ay - lzx * az
        return ax, ay, az
    return full


def _lag_state(actuator, time_constant, i):
    """Return body i's applied torque tau_a (N m) and time constant T (s)."""


@numba.extending.overload(_lag_state, inline='always', jit_options=_INLINE)
def _lag_state_cases(actuator, time_constant, i):
    if _absent(actuator):
        # No lag: placeholders that nothing uses (the compiler drops them).
        return lambda actuator, time_constant, i: (0.0, 0.0, 0.0, 1.0)
    return lambda actuator, time_constant, i: (actuator[0, i], actuator[1, i], actuator[2, i],
                                               time_constant[i])


def _lag_rate(actuator, sx, sy, sz, ux, uy, uz, lag):
    """Return tau_a' = (tau_sat - tau_a) / T, N m/s (a division, as rk4_step_lagged)."""


@numba.extending.overload(_lag_rate, inline='always', jit_options=_INLINE)
def _lag_rate_cases(actuator, sx, sy, sz, ux, uy, uz, lag):
    if _absent(actuator):
        return lambda actuator, sx, sy, sz, ux, uy, uz, lag: (0.0, 0.0, 0.0)
    return lambda actuator, sx, sy, sz, ux, uy, uz, lag: ((sx - ux) / lag, (sy - uy) / lag,
                                                          (sz - uz) / lag)


def _stage_torque(actuator, disturbance, sx, sy, sz, ux, uy, uz, i):
    """Return the torque (N m) acting at a stage: the command, or tau_a, plus disturbance."""


@numba.extending.overload(_stage_torque, inline='always', jit_options=_INLINE)
def _stage_torque_cases(actuator, disturbance, sx, sy, sz, ux, uy, uz, i):
    if _absent(actuator) and _absent(disturbance):
        # The ideal plant: the caller's torque as it is.
        return lambda actuator, disturbance, sx, sy, sz, ux, uy, uz, i: (sx, sy, sz)
    if _absent(actuator):
        return lambda actuator, disturbance, sx, sy, sz, ux, uy, uz, i: (
            sx + disturbance[0, i], sy + disturbance[1, i], sz + disturbance[2, i])
    if _absent(disturbance):
        # rk4_step_lagged adds the disturbance always, a zero one too (u + 0.0 is not u
        # for u = -0.0): so here.
        return lambda actuator, disturbance, sx, sy, sz, ux, uy, uz, i: (
            ux + 0.0, uy + 0.0, uz + 0.0)
    return lambda actuator, disturbance, sx, sy, sz, ux, uy, uz, i: (
        ux + disturbance[0, i], uy + disturbance[1, i], uz + disturbance[2, i])


def _store_quaternion(q, i, s1, s2, s3, s4, h, half, sixth):
    """Advance body i's quaternion from omega's stage states, in place (not normalised)."""


@numba.extending.overload(_store_quaternion, inline='always', jit_options=_INLINE)
def _store_quaternion_cases(q, i, s1, s2, s3, s4, h, half, sixth):
    if _absent(q):
        return lambda q, i, s1, s2, s3, s4, h, half, sixth: None

    def store(q, i, s1, s2, s3, s4, h, half, sixth):
        q[0, i], q[1, i], q[2, i], q[3, i] = _step_quaternion(q, i, s1, s2, s3, s4, h, half,
                                                              sixth)
    return store


def _normalize_after(q, first, last):
    """Renormalise the chunk's quaternions, if there are any."""


@numba.extending.overload(_normalize_after, inline='always', jit_options=_INLINE)
def _normalize_after_cases(q, first, last):
    if _absent(q):
        return lambda q, first, last: None
    return lambda q, first, last: _normalize_chunk(q, first, last)


def _store_lag(actuator, i, ux, uy, uz):
    """Store body i's new tau_a, if the lag is on."""


@numba.extending.overload(_store_lag, inline='always', jit_options=_INLINE)
def _store_lag_cases(actuator, i, ux, uy, uz):
    if _absent(actuator):
        return lambda actuator, i, ux, uy, uz: None

    def store(actuator, i, ux, uy, uz):
        actuator[0, i], actuator[1, i], actuator[2, i] = ux, uy, uz
    return store


# The RK4 step of one body, and the loop over bodies ---------------------------------------

@numba.njit(inline='always', **_JIT)
def _step_body(w, j, tensor, actuator, time_constant, t1, t2, t4, disturbance, i, h, half,
               sixth):
    """
    One RK4 step of body i; returns omega, tau_a and omega's stage states 1 to 4.

    The stages of rigid_body.rk4_step_lagged (with a lag) or of rk4_step_model (without),
    with the model's Euler equations (:func:`_rate`). Without any model this is exactly
    _rk4's arithmetic: principal rates, the caller's torque at the stage times.
    """
    wx, wy, wz = w[0, i], w[1, i], w[2, i]
    m = _body_model(j, tensor, i)
    ux, uy, uz, lag = _lag_state(actuator, time_constant, i)
    sx, sy, sz = t1[0, i], t1[1, i], t1[2, i]
    g1x, g1y, g1z = _lag_rate(actuator, sx, sy, sz, ux, uy, uz, lag)
    tx, ty, tz = _stage_torque(actuator, disturbance, sx, sy, sz, ux, uy, uz, i)
    a1x, a1y, a1z = _rate(wx, wy, wz, tx, ty, tz, m, tensor)
    u2x, u2y, u2z = ux + half * g1x, uy + half * g1y, uz + half * g1z
    w2x, w2y, w2z = wx + half * a1x, wy + half * a1y, wz + half * a1z
    sx, sy, sz = t2[0, i], t2[1, i], t2[2, i]
    g2x, g2y, g2z = _lag_rate(actuator, sx, sy, sz, u2x, u2y, u2z, lag)
    tx, ty, tz = _stage_torque(actuator, disturbance, sx, sy, sz, u2x, u2y, u2z, i)
    a2x, a2y, a2z = _rate(w2x, w2y, w2z, tx, ty, tz, m, tensor)
    u3x, u3y, u3z = ux + half * g2x, uy + half * g2y, uz + half * g2z
    w3x, w3y, w3z = wx + half * a2x, wy + half * a2y, wz + half * a2z
    g3x, g3y, g3z = _lag_rate(actuator, sx, sy, sz, u3x, u3y, u3z, lag)
    tx, ty, tz = _stage_torque(actuator, disturbance, sx, sy, sz, u3x, u3y, u3z, i)
    a3x, a3y, a3z = _rate(w3x, w3y, w3z, tx, ty, tz, m, tensor)
    u4x, u4y, u4z = ux + h * g3x, uy + h * g3y, uz + h * g3z
    w4x, w4y, w4z = wx + h * a3x, wy + h * a3y, wz + h * a3z
    sx, sy, sz = t4[0, i], t4[1, i], t4[2, i]
    g4x, g4y, g4z = _lag_rate(actuator, sx, sy, sz, u4x, u4y, u4z, lag)
    tx, ty, tz = _stage_torque(actuator, disturbance, sx, sy, sz, u4x, u4y, u4z, i)
    a4x, a4y, a4z = _rate(w4x, w4y, w4z, tx, ty, tz, m, tensor)
    return ((wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x),
             wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y),
             wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)),
            (ux + sixth * (g1x + 2.0 * g2x + 2.0 * g3x + g4x),
             uy + sixth * (g1y + 2.0 * g2y + 2.0 * g3y + g4y),
             uz + sixth * (g1z + 2.0 * g2z + 2.0 * g3z + g4z)),
            (wx, wy, wz), (w2x, w2y, w2z), (w3x, w3y, w3z), (w4x, w4y, w4z))


@numba.njit(inline='always', **_JIT)
def _step_quaternion(q, i, s1, s2, s3, s4, h, half, sixth):
    """One RK4 step of body i's quaternion from omega's stage states; not normalised."""
    qx, qy, qz, qw = q[0, i], q[1, i], q[2, i], q[3, i]
    b1 = _quaternion_rate(qx, qy, qz, qw, s1[0], s1[1], s1[2])
    b2 = _quaternion_rate(qx + half * b1[0], qy + half * b1[1], qz + half * b1[2],
                          qw + half * b1[3], s2[0], s2[1], s2[2])
    b3 = _quaternion_rate(qx + half * b2[0], qy + half * b2[1], qz + half * b2[2],
                          qw + half * b2[3], s3[0], s3[1], s3[2])
    b4 = _quaternion_rate(qx + h * b3[0], qy + h * b3[1], qz + h * b3[2],
                          qw + h * b3[3], s4[0], s4[1], s4[2])
    return (qx + sixth * (b1[0] + 2.0 * b2[0] + 2.0 * b3[0] + b4[0]),
            qy + sixth * (b1[1] + 2.0 * b2[1] + 2.0 * b3[1] + b4[1]),
            qz + sixth * (b1[2] + 2.0 * b2[2] + 2.0 * b3[2] + b4[2]),
            qw + sixth * (b1[3] + 2.0 * b2[3] + 2.0 * b3[3] + b4[3]))


@numba.njit(inline='always', **_JIT)
def _chunk(omega, q, inertia, tensor, actuator, time_constant, t1, t2, t4, disturbance, first,
           last, h, lx, ly, lz):
    """One RK4 step of bodies first..last, in place: the one loop, every model included."""
    half, sixth = 0.5 * h, h / 6.0
    for k in range(first, last):
        i = numba.uint64(k)
        new, lagged, s1, s2, s3, s4 = _step_body(omega, inertia, tensor, actuator,
                                                 time_constant, t1, t2, t4, disturbance, i,
                                                 h, half, sixth)
        _store_quaternion(q, i, s1, s2, s3, s4, h, half, sixth)
        omega[0, i], omega[1, i], omega[2, i] = (_clip(new[0], lx), _clip(new[1], ly),
                                                 _clip(new[2], lz))
        _store_lag(actuator, i, lagged[0], lagged[1], lagged[2])
    _normalize_after(q, first, last)


def _record_lag(actuator_record, actuator, k, first, last):
    """Write tau_a of bodies first..last after step k into actuator_record, if kept."""


@numba.extending.overload(_record_lag, inline='always', jit_options=_INLINE)
def _record_lag_cases(actuator_record, actuator, k, first, last):
    if _absent(actuator_record):
        return lambda actuator_record, actuator, k, first, last: None

    def store(actuator_record, actuator, k, first, last):
        if actuator_record.shape[0] > 0:
            for j in range(first, last):
                i = numba.uint64(j)
                actuator_record[k + 1, i, 0] = actuator[0, i]
                actuator_record[k + 1, i, 1] = actuator[1, i]
                actuator_record[k + 1, i, 2] = actuator[2, i]
    return store


@numba.njit(inline='always', **_JIT)
def _rk4_loop(omega, orientation, inertia, torque_start, torque_mid, torque_end, h, steps,
              limit, record, tensor, actuator, time_constant, disturbance, actuator_record):
    """Run the loop of rk4_rows and rk4_model_rows: chunks of bodies, all steps of a chunk."""
    n = omega.shape[1]
    attitude = orientation.shape[1] == n and n > 0
    keep = record.shape[0] > 0
    lx, ly, lz = limit[0], limit[1], limit[2]
    for first in range(0, n, CHUNK):
        last = min(first + CHUNK, n)
        for k in range(steps):
            if attitude:
                _chunk(omega, orientation, inertia, tensor, actuator, time_constant,
                       torque_start, torque_mid, torque_end, disturbance, first, last, h, lx,
                       ly, lz)
            else:
                _chunk(omega, None, inertia, tensor, actuator, time_constant, torque_start,
                       torque_mid, torque_end, disturbance, first, last, h, lx, ly, lz)
            if keep:
                for j in range(first, last):
                    i = numba.uint64(j)
                    record[k + 1, i, 0] = omega[0, i]
                    record[k + 1, i, 1] = omega[1, i]
                    record[k + 1, i, 2] = omega[2, i]
            _record_lag(actuator_record, actuator, k, first, last)


@numba.njit(**_JIT)
def rk4_rows(omega, orientation, inertia, torque_start, torque_mid, torque_end, h, steps,
             limit, record):
    """
    Advance N bodies by steps RK4 steps of h seconds, in place: the ideal plant.

    omega: (3, N) rad/s, overwritten with the result. orientation: (4, N)
    quaternions [x, y, z, w] advanced in the same RK4 stages and renormalised
    after every step (as rigid_body.rk4_step_attitude), or a (4, 0) array for no
    attitude. inertia: (3, N) principal moments, kg m^2. torque_start,
    torque_mid, torque_end: (3, N) N m at t, t + h/2, t + h of every step; pass
    one array three times for a zero-order hold (with steps > 1 the torque is
    held for all of them). limit: (3,) rad/s, the per-axis rate clamp after
    every step (np.inf for none: the same bits as no clamp). record: a
    (steps + 1, N, 3) array whose rows 1..steps receive omega after each step
    (row 0 is the caller's), or a (0, N, 3) array to keep only the final state.

    Bodies go in chunks of CHUNK, all steps of a chunk at once, so each chunk's
    rows stay in cache. :func:`rk4_model_rows` is the same with the fidelity models.
    """
    _rk4_loop(omega, orientation, inertia, torque_start, torque_mid, torque_end, h, steps,
              limit, record, None, None, None, None, None)


@numba.njit(**_JIT)
def rk4_model_rows(omega, orientation, inertia, torque_start, torque_mid, torque_end, h, steps,
                   limit, record, tensor, actuator, time_constant, disturbance,
                   actuator_record):
    """
    Advance N bodies by steps RK4 steps of h seconds, in place, with the fidelity models.

    The arguments of :func:`rk4_rows`, then the models, each None for off:

    * tensor: (9, N) rows [J_xy, J_xz, J_yz, d_x, d_y, d_z, l_yx, l_zx, l_zy] of
      each body's full inertia tensor and its LDL^T factor (kg m^2, kg m^2,
      dimensionless), the fields of rigid_body.InertiaTensor after the diagonal,
      which inertia (3, N) then holds; omega' is rigid_body._tensor_rhs's solve.
    * actuator: (3, N) the applied torque tau_a in N m, advanced in place in the
      same RK4 stages, tau_a' = (tau_sat - tau_a) / T, with time_constant (N,)
      T in s, each > 0; the torque rows are then tau_sat, disturbance (3, N)
      N m is the unlagged torque held over the steps (None: zero), and
      actuator_record (steps + 1, N, 3) or (0, N, 3) receives tau_a after each
      step as record does omega (None: not kept). This is
      rigid_body.rk4_step_lagged's order of operations.
    * disturbance without the lag: added to the torque at every stage.

    With every model None it is exactly :func:`rk4_rows`.
    """
    _rk4_loop(omega, orientation, inertia, torque_start, torque_mid, torque_end, h, steps,
              limit, record, tensor, actuator, time_constant, disturbance, actuator_record)


@numba.njit(inline='always', **_JIT)
def _attitude_error(q, r, i):
    """
    Return e = 2 sign(w) vec(r^-1 (x) q) of body i: the rotation from setpoint r to q.

    vec is the vector part of the quaternion product, sign(w) of its scalar part
    (+1 at 0), so e is the shorter rotation; |e| = 2 sin(angle / 2) <= 2, and e
    is the rotation vector in rad to second order in the angle.
    """
    qx, qy, qz, qw = q[0, i], q[1, i], q[2, i], q[3, i]
    rx, ry, rz, rw = -r[0, i], -r[1, i], -r[2, i], r[3, i]
    ex = rw * qx + qw * rx + (ry * qz - rz * qy)
    ey = rw * qy + qw * ry + (rz * qx - rx * qz)
    ez = rw * qz + qw * rz + (rx * qy - ry * qx)
    ew = rw * qw - (rx * qx + ry * qy + rz * qz)
    sign = -2.0 if ew < 0.0 else 2.0
    return sign * ex, sign * ey, sign * ez


@numba.njit(inline='always', **_JIT)
def _command(action, active, i, a):
    """Return the action of vehicle i on axis a clipped to [-1, 1] (NaN stays), 0 if idle."""
    if not active[i]:
        return 0.0
    u = action[i, a]
    if u > 1.0:
        return 1.0
    if u < -1.0:
        return -1.0
    return u


def _task_torque(actuator, disturbance, i, a, saturated):
    """Return the torque row's value (N m): what the task's RK4 takes as its torque."""


@numba.extending.overload(_task_torque, inline='always', jit_options=_INLINE)
def _task_torque_cases(actuator, disturbance, i, a, saturated):
    if not _absent(actuator):
        # The command into the lag; the disturbance goes beside it (_lag_disturbance).
        return lambda actuator, disturbance, i, a, saturated: saturated
    if _absent(disturbance):
        # The saturated command plus a zero disturbance, as Simulator.step forms it.
        return lambda actuator, disturbance, i, a, saturated: saturated + 0.0
    return lambda actuator, disturbance, i, a, saturated: saturated + disturbance[a, i]


def _lag_disturbance(actuator, disturbance):
    """Return the disturbance rows the RK4 adds at its stages: with the lag only."""


@numba.extending.overload(_lag_disturbance, inline='always', jit_options=_INLINE)
def _lag_disturbance_cases(actuator, disturbance):
    if _absent(actuator) or _absent(disturbance):
        return lambda actuator, disturbance: None
    return lambda actuator, disturbance: disturbance


def _keep_lag(actuator, saved, i, save):
    """Save vehicle i's tau_a into saved rows 7..9 (save) or restore it from them."""


@numba.extending.overload(_keep_lag, inline='always', jit_options=_INLINE)
def _keep_lag_cases(actuator, saved, i, save):
    if _absent(actuator):
        return lambda actuator, saved, i, save: None

    def keep(actuator, saved, i, save):
        for a in range(3):
            if save:
                saved[7 + a, i] = actuator[a, i]
            else:
                actuator[a, i] = saved[7 + a, i]
    return keep


@numba.njit(inline='always', **_JIT)
def _task_step(omega, orientation, setpoint, inertia, action, active, max_torque, limit,
               weights, penalty, h, max_steps, steps, torque, saved, obs, reward, terminated,
               truncated, tensor, actuator, time_constant, disturbance):
    """Take the step of attitude_task_step and attitude_task_step_models."""
    n = omega.shape[1]
    idle = 0
    for k in range(n):
        i = numba.uint64(k)
        for a in range(3):
            torque[a, i] = _task_torque(actuator, disturbance, i, a, _clip(
                _command(action, active, i, a) * max_torque[a], max_torque[a]))
        if not active[i]:
            idle += 1
    if idle:
        for k in range(n):
            i = numba.uint64(k)
            if not active[i]:
                for a in range(3):
                    saved[a, i] = omega[a, i]
                for a in range(4):
                    saved[3 + a, i] = orientation[a, i]
                _keep_lag(actuator, saved, i, True)
    _chunk(omega, orientation, inertia, tensor, actuator, time_constant, torque, torque, torque,
           _lag_disturbance(actuator, disturbance), 0, n, h, limit[0], limit[1], limit[2])
    if idle:
        for k in range(n):
            i = numba.uint64(k)
            if not active[i]:
                for a in range(3):
                    omega[a, i] = saved[a, i]
                for a in range(4):
                    orientation[a, i] = saved[3 + a, i]
                _keep_lag(actuator, saved, i, False)
    for k in range(n):
        i = numba.uint64(k)
        ex, ey, ez = _attitude_error(orientation, setpoint, i)
        wx, wy, wz = omega[0, i], omega[1, i], omega[2, i]
        ux, uy, uz = (_command(action, active, i, 0), _command(action, active, i, 1),
                      _command(action, active, i, 2))
        finite = math.isfinite(ex + ey + ez + wx + wy + wz + ux + uy + uz)
        if not finite:
            # Nothing non-finite leaves: the observation of a diverged vehicle is zero.
            ex, ey, ez, wx, wy, wz, ux, uy, uz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        obs[i, 0], obs[i, 1], obs[i, 2] = ex, ey, ez
        obs[i, 3], obs[i, 4], obs[i, 5] = wx, wy, wz
        obs[i, 6], obs[i, 7], obs[i, 8] = ux, uy, uz
        if not active[i]:
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = steps[i] >= max_steps
            continue
        steps[i] += 1
        out = not finite or (abs(wx) >= limit[0]) or (abs(wy) >= limit[1]) or (
            abs(wz) >= limit[2])
        cost = (weights[0] * (ex * ex + ey * ey + ez * ez)
                + weights[1] * (wx * wx + wy * wy + wz * wz)
                + weights[2] * (ux * ux + uy * uy + uz * uz))
        reward[i] = -cost - penalty * (max_steps - steps[i]) if out else -cost
        terminated[i] = out
        truncated[i] = steps[i] >= max_steps


@numba.njit(**_JIT)
def attitude_task_step(omega, orientation, setpoint, inertia, action, active, max_torque,
                       limit, weights, penalty, h, max_steps, steps, torque, saved, obs,
                       reward, terminated, truncated):
    """
    One step of the attitude-tracking task for N vehicles: torque, RK4, observation, reward.

    omega (3, N) rad/s and orientation (4, N) [x, y, z, w] are advanced in place by
    the RK4 of :func:`rk4_rows` (zero-order hold, rate clamp at limit (3,) rad/s)
    with torque = clip(action, -1, 1) * max_torque (N m), action (N, 3), held
    over the step; inertia (3, N) kg m^2; setpoint (4, N). Bodies whose
    active[i] is False (NEXT_STEP auto-reset: their state was just reset) are not
    advanced, get action 0, reward 0 and no termination. torque (3, N) and saved
    (7, N) are scratch rows. :func:`attitude_task_step_models` is the same with the
    fidelity models.

    Writes obs (N, 9) float32 = [e (3), omega (3), applied action (3)] with e the
    :func:`_attitude_error`; reward (N,) = -(weights[0] |e|^2 + weights[1]
    |omega|^2 + weights[2] |action|^2), and on termination penalty (per step)
    times the steps left to max_steps more, so that ending early never pays;
    terminated (N,): the state is not finite, or the rate clamp holds an axis
    (|omega_k| >= limit_k: the vehicle left its rate envelope); steps (N,) counts
    each vehicle's steps and truncated (N,) is steps >= max_steps.
    """
    _task_step(omega, orientation, setpoint, inertia, action, active, max_torque, limit,
               weights, penalty, h, max_steps, steps, torque, saved, obs, reward, terminated,
               truncated, None, None, None, None)


@numba.njit(**_JIT)
def attitude_task_step_models(omega, orientation, setpoint, inertia, action, active,
                              max_torque, limit, weights, penalty, h, max_steps, steps,
                              torque, saved, obs, reward, terminated, truncated, tensor,
                              actuator, time_constant, disturbance):
    """
    :func:`attitude_task_step` with the plant's fidelity models, each None for off.

    As in :func:`rk4_model_rows`: tensor (9, N) the factor rows of the full inertia
    tensor; actuator (3, N) tau_a in N m (advanced in place) with time_constant
    (N,) s, the lag of the saturated command; disturbance (3, N) N m, held over
    the step and not lagged. saved has 10 rows with the lag. The torque is formed
    as Simulator.step forms it: the saturated command plus the disturbance (a zero
    one when there is none), or with the lag the saturated command into the lag
    and the disturbance beside it.
    """
    _task_step(omega, orientation, setpoint, inertia, action, active, max_torque, limit,
               weights, penalty, h, max_steps, steps, torque, saved, obs, reward, terminated,
               truncated, tensor, actuator, time_constant, disturbance)


@numba.njit(**_JIT)
def attitude_task_observe(omega, orientation, setpoint, obs):
    """Write the task's observation (N, 9) of vehicles at rest on their actions (reset)."""
    for k in range(omega.shape[1]):
        i = numba.uint64(k)
        ex, ey, ez = _attitude_error(orientation, setpoint, i)
        obs[i, 0], obs[i, 1], obs[i, 2] = ex, ey, ez
        obs[i, 3], obs[i, 4], obs[i, 5] = omega[0, i], omega[1, i], omega[2, i]
        obs[i, 6], obs[i, 7], obs[i, 8] = 0.0, 0.0, 0.0


def _checked(name, array, rows, n, dtype=np.float64):
    if not isinstance(array, np.ndarray) or array.dtype != dtype or array.ndim != 2:
        raise ValueError(f'{name} must be a 2-D {np.dtype(dtype).name} numpy array')
    if array.shape != (rows, n):
        raise ValueError(f'{name} must have shape ({rows}, {n}), got {array.shape}')
    if not array.flags.c_contiguous or not array.flags.writeable:
        raise ValueError(f'{name} must be C-contiguous and writable')
    return array


def _time_constants(value, n):
    """Return T (s) as the (N,) row of rk4_rows, each finite and > 0, or raise one line."""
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


def rk4(omega, inertia, torque_start, h, steps=1, orientation=None, torque_mid=None,
        torque_end=None, limit=None, record=None, tensor=None, actuator=None,
        time_constant=None, disturbance=None, actuator_record=None):
    """
    Check the rows and run :func:`rk4_rows`; the entry point for code holding its own rows.

    The raw kernel reads and writes by index without bounds checks, so a
    mis-shaped row would read or write outside its array; this wrapper refuses
    anything but the layout of :func:`rk4_rows` with one ValueError line.
    torque_mid and torque_end default to torque_start (a zero-order hold),
    orientation to none, limit (3 values, rad/s) to no clamp, record to none.

    The fidelity models (see :func:`rk4_rows`): tensor (9, N) factor rows, made
    by :func:`tensor_rows`, with inertia the tensor's diagonal; actuator (3, N)
    tau_a in N m, advanced in place, with time_constant T in s (a number for all
    bodies or an (N,) row, each finite and > 0); disturbance (3, N) N m, held
    and not lagged (with the lag, none is a zero disturbance, as
    Simulator.step); actuator_record as record, for tau_a. Returns omega
    (advanced in place).
    """
    if not isinstance(omega, np.ndarray) or omega.ndim != 2:
        raise ValueError('omega must be a 2-D float64 numpy array of shape (3, N)')
    n = omega.shape[1]
    _checked('omega', omega, 3, n)
    _checked('inertia', inertia, 3, n)
    _checked('torque_start', torque_start, 3, n)
    mid = torque_start if torque_mid is None else _checked('torque_mid', torque_mid, 3, n)
    end = torque_start if torque_end is None else _checked('torque_end', torque_end, 3, n)
    q = _EMPTY_ORIENTATION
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
    if actuator is None:
        if time_constant is not None or actuator_record is not None:
            raise ValueError('time_constant and actuator_record need actuator (the lag state)')
        if tensor is None and disturbance is None:
            rk4_rows(omega, q, inertia, torque_start, mid, end, float(h), steps, bound, record)
        else:
            rk4_model_rows(omega, q, inertia, torque_start, mid, end, float(h), steps, bound,
                           record, tensor, None, None, disturbance, None)
        return omega
    _checked('actuator', actuator, 3, n)
    if time_constant is None:
        raise ValueError('actuator (the lag state) needs time_constant (s)')
    lag = _time_constants(time_constant, n)
    held = np.zeros((3, n)) if disturbance is None else disturbance
    rk4_model_rows(omega, q, inertia, torque_start, mid, end, float(h), steps, bound, record,
                   tensor, actuator, lag, held,
                   _checked_record('actuator_record', actuator_record, steps, n))
    return omega


def tensor_rows(inertia, products):
    """
    Return the (9, N) tensor rows of :func:`rk4_rows` for N bodies' full inertia tensors.

    inertia: (3, N) rows of the diagonal [J_xx, J_yy, J_zz], products: (3, N) rows
    of [J_xy, J_xz, J_yz], both kg m^2 (either may be 3 values for all). Each body
    is factorised as :meth:`.rigid_body.InertiaTensor.of` does it, the same
    operations in the same order; ValueError names the first body whose tensor
    is not positive definite.
    """
    diagonal = np.asarray(inertia, dtype=float)
    off = np.asarray(products, dtype=float)
    model = rigid_body.InertiaTensor.batch(diagonal.T, off.T)
    return np.array(np.broadcast_arrays(*model[3:]))


_EMPTY_ORIENTATION = np.empty((4, 0))


def compile_all(task=True, models=False):
    """
    Compile, or load from the cache, every kernel signature the package uses; return seconds.

    task=False leaves out the learning task's kernels (what a single-body user would load);
    models=True adds the signatures of the fidelity models (full inertia tensor, actuator
    lag, disturbance rows), which are otherwise compiled on their first use.
    """
    start = time.perf_counter()
    omega = np.zeros((3, 1))
    q = np.zeros((4, 1))
    q[3] = 1.0
    inertia = np.ones((3, 1))
    inf = np.full(3, np.inf)
    rk4_rows(omega, q, inertia, omega, omega, omega, 0.01, 1, inf, np.zeros((0, 1, 3)))
    normalize_rows(q)
    tensor, lag, row = np.zeros((9, 1)), np.ones(1), np.zeros((3, 1))
    tensor[3:6] = 1.0
    if models:
        for t in (tensor, None):
            rk4(omega, inertia, row, 0.01, orientation=q, tensor=t, actuator=row.copy(),
                time_constant=lag)
        rk4(omega, inertia, row, 0.01, orientation=q, tensor=tensor)
        rk4(omega, inertia, row, 0.01, orientation=q, disturbance=row)
    if task:
        flags = np.ones(1, dtype=np.bool_)
        obs = np.zeros((1, 9), dtype=np.float32)
        args = (omega, q, q.copy(), inertia, np.zeros((1, 3)), flags, np.ones(3), inf,
                np.ones(3), 1.0, 0.01, 10, np.zeros(1, dtype=np.int64), np.zeros((3, 1)),
                np.zeros((10, 1)), obs, np.zeros(1), flags.copy(), flags.copy())
        attitude_task_step(*args)
        if models:
            for t in (None, tensor):
                for u in (None, row.copy()):
                    for d in (None, row):
                        if t is not None or u is not None or d is not None:
                            attitude_task_step_models(*args, t, u, None if u is None else lag,
                                                      d)
        attitude_task_observe(omega, q, q.copy(), obs)
    return time.perf_counter() - start


def cache_dir():
    """Return the directory holding this module's compiled kernels (numba's locator)."""
    return rk4_rows._cache._cache_path
