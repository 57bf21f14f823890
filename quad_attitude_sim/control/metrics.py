"""
The figures of one closed-loop run with an attitude step, accumulated sample by sample.

A campaign run holds level (the identity) until ``step_time``, then the setpoint steps to
``target`` (a unit quaternion, the step's rotation of angle A about the unit axis n). At
each sample k = 0 .. n of the loop (time t_k, the true attitude q_k, the setpoint in
force, whether the controller saturated an axis), :func:`sample` folds the sample into a
tuple of running values; :func:`finish` turns those into the figures:

* ``rise_time`` (s): from the first sample at which the body has turned 10 % of the step
  along n to the first at which it has turned 90 %, both measured on the sine of the
  half angle: the projection p = vec(q) . n (the sign of q taken so that w >= 0)
  against 0.1 sin(A / 2) and 0.9 sin(A / 2), linearly interpolated between samples (a
  level reached at the step's first sample counts from that sample's time);
* ``overshoot`` (% of A): max(0, 2 asin(max p) - A) / A * 100;
* ``settling_time`` (s, from the step): the error to the target, |vec(q_e)| with
  q_e = target^* (x) q, stays within band sin(A / 2) from that sample to the run's end;
  NaN when the last sample is outside, 0 when no sample after the step is;
* ``peak_error`` (rad): the largest error angle 2 asin |vec(q_e)| to the setpoint in
  force, outside the transient window step_time <= t < step_time + transient;
* ``final_error`` (rad): the error angle at the last sample;
* ``saturation_time`` (s): h times the number of samples k < n whose torque command was
  saturated on some axis (each is held over one step).

The step figures are NaN when the step comes after the run's end or A is zero. Only
``+ - * /``, ``math.sqrt`` and ``math.atan2`` act in :func:`levels` and :func:`sample`,
so the campaign kernel compiles them as they are and vehicle i of a batch gets the bits
of the interpreted accumulation of its run (:func:`of_run`); the arcsines of
:func:`finish` are taken once per run, after the loop.
"""

import math

import numpy as np

from ..physics import quaternion

__all__ = ['FIELDS', 'finish', 'levels', 'of_run', 'sample', 'start']

# The figures finish() returns, in order.
FIELDS = ('rise_time', 'overshoot', 'settling_time', 'peak_error', 'final_error',
          'saturation_time')
# The running values of sample(), in order (see start()).
_RUNNING = ('time_low', 'time_high', 'previous_p', 'previous_t', 'largest_p', 'last_outside',
            'peak', 'saturated_samples', 'final')


def levels(target, band):
    """
    Return (axis, angle, low, high, inside) of a step from level to target.

    target: unit quaternion [x, y, z, w]; band: the settling band as a fraction of the
    step. With s = |vec(target)| = sin(A / 2): axis (3 floats) is the step's unit axis
    (zeros for no step), angle A = 2 atan2(s, w) in rad, low = 0.1 s, high = 0.9 s,
    inside = band s: the levels :func:`sample` compares with. Plain floats, ``math.sqrt``
    and ``math.atan2`` only, so the campaign kernel compiles it as it is.
    """
    x, y, z, w = quaternion.shortest(target)
    s = math.sqrt(x * x + y * y + z * z)
    if s == 0.0:
        return (0.0, 0.0, 0.0), 0.0, math.inf, math.inf, 0.0
    return (x / s, y / s, z / s), 2.0 * math.atan2(s, w), 0.1 * s, 0.9 * s, band * s


def start():
    """Return the running values before the first sample (see the module docstring)."""
    return (math.nan, math.nan, 0.0, math.nan, -math.inf, -1.0, 0.0, 0.0, 0.0)


def _cross(time, p, previous_p, previous_t, level):
    """Return the time p reached level between the previous sample and this one."""
    if previous_t != previous_t:
        return time
    return previous_t + (level - previous_p) / (p - previous_p) * (time - previous_t)


def sample(running, k, time, q, setpoint, flags, step):
    """
    Return the running values with sample k folded in.

    time: t_k in s; q: the true unit attitude [x, y, z, w]; setpoint: the setpoint in
    force at t_k (the target once stepped); flags: (stepped, hold, saturated): t_k >=
    step_time, the sample counts for the peak error (outside the transient window), the
    command of this sample was saturated and is held over a step (False for the last
    sample); step: (axis, low, high, inside) from :func:`levels`.
    """
    (time_low, time_high, previous_p, previous_t, largest_p, last_outside, peak,
     saturated_samples, final) = running
    stepped, hold, saturated = flags
    axis, low, high, inside = step
    ex, ey, ez, _ = quaternion.multiply(quaternion.conjugate(setpoint), q)
    error = math.sqrt(ex * ex + ey * ey + ez * ez)
    if hold and error > peak:
        peak = error
    if saturated:
        saturated_samples += 1.0
    if stepped:
        x, y, z, _ = quaternion.shortest(q)
        p = x * axis[0] + y * axis[1] + z * axis[2]
        if time_low != time_low and p >= low:
            time_low = _cross(time, p, previous_p, previous_t, low)
        if time_high != time_high and p >= high:
            time_high = _cross(time, p, previous_p, previous_t, high)
        if p > largest_p:
            largest_p = p
        if error > inside:
            last_outside = float(k)
        previous_p, previous_t = p, time
    return (time_low, time_high, previous_p, previous_t, largest_p, last_outside, peak,
            saturated_samples, error)


def finish(running, steps, step_ns, step_time, angle):
    """
    Return the figures (FIELDS, in order) of runs from their running values.

    running: 9 arrays (N,) (or floats) of the running values after the last sample;
    steps: n, the steps of each run; step_ns: the step in integer ns; step_time (s)
    and angle (rad): each run's step, arrays (N,) or floats. Returns a dict of float
    arrays (N,).
    """
    r = [np.asarray(v, dtype=float) for v in running]
    time_low, time_high, _, previous_t, largest_p, last_outside, peak, saturated, final = r
    step_time = np.asarray(step_time, dtype=float)
    angle = np.asarray(angle, dtype=float)
    with np.errstate(all='ignore'):
        reached = (previous_t == previous_t) & (angle > 0.0)
        rise = np.where(reached, time_high - time_low, np.nan)
        turned = 2.0 * np.arcsin(np.clip(largest_p, -1.0, 1.0))
        overshoot = np.where(reached, np.maximum(0.0, (turned - angle) / angle * 100.0),
                             np.nan)
        # The first sample from which the error stays inside the band (the step's own
        # time when none is outside).
        inside_from = (last_outside + 1.0) * step_ns / 1e9
        settling = np.where(last_outside < 0.0, 0.0, inside_from - step_time)
        settling = np.where(reached & (last_outside < steps), settling, np.nan)
    return {'rise_time': rise, 'overshoot': overshoot, 'settling_time': settling,
            'peak_error': 2.0 * np.arcsin(np.minimum(peak, 1.0)),
            'final_error': 2.0 * np.arcsin(np.minimum(final, 1.0)),
            'saturation_time': saturated * (step_ns / 1e9)}


def of_run(run, step_time, target, band, transient):
    """
    Return the running values of a :class:`~.closed_loop.ClosedLoopRun` (interpreted).

    The run's setpoint is level before step_time (s) and target (a unit quaternion)
    from it on; band as in :func:`levels`; transient in s. The same accumulation as
    the campaign kernel's, so :func:`finish` gives the same figures.
    """
    axis, _, low, high, inside = levels(target, band)
    running = start()
    steps = len(run.time_ns) - 1
    for k in range(steps + 1):
        t = int(run.time_ns[k]) / 1e9
        stepped = not t < step_time
        hold = not (stepped and t < step_time + transient)
        setpoint = tuple(float(v) for v in run.attitude_setpoint[k])
        q = tuple(float(v) for v in run.orientation[k])
        saturated = k < steps and bool(run.saturated[k].any())
        running = sample(running, k, t, q, setpoint, (stepped, hold, saturated),
                         (axis, low, high, inside))
    return running
