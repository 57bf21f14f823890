"""
The attitude estimator: an explicit complementary filter with gyro-bias estimation, no ROS.

Mahony, Hamel and Pflimlin's explicit complementary filter on SO(3) (IEEE TAC 53(5),
2008) in quaternion form, with the magnetometer fused on the heading only (as PX4's
``attitude_estimator_q``), so that it never tilts the estimate. One sample of the
gyro omega_m (rad/s), the accelerometer a (m/s^2, any scale: it is normalised) and
optionally the magnetometer m (T, any scale), dt s after the previous one::

    u = a / |a|                          measured "up" in the body frame
    v = R(q)^T (0, 0, 1)                 estimated "up"
    e = u x v                            (|e| = sin of the tilt error)
    with m:  psi = atan2(h_y, h_x), h = R(q) m      heading of the field's horizontal part
             e += R(q)^T (0, 0, -wrap(psi - (pi/2 - declination)))
    b     = b - k_I e dt                 the gyro bias estimate, rad/s
    omega = omega_m - b + k_P e          the rate that turns the estimate
    q     = normalize(q + dt q'(q, omega)),   q' = 0.5 q (x) (0, omega)

The world frame inside is ENU (REP 103): at rest the accelerometer reads +g up
(REP 145), and the horizontal field points at true north turned east by the
declination, i.e. at pi/2 - declination from east. The published orientation is
turned into ``world_frame`` (ENU, NED or NWU, as imu_filter_madgwick) at the end.
The rates given out are omega_m - b, the gyro corrected by the bias estimate.

:func:`filter_step` is the filter written once, one body, plain floats and only
``+ - * /``, ``math.sqrt`` and ``math.atan2`` (the rules of the package's compiled
physics), so a batch kernel can compile it; :class:`AttitudeEstimator` is its
stateful shell for the attitude_estimator node and the offline closed loop (the same
code in both, so the lockstep DDS loop and the offline loop give the same bits).

:func:`orientation_variance` gives the estimate's variance per axis (rad^2) from the
noise the raw messages carry: the filter is, per tilt axis, the first-order loop
x' = -k_P x + k_P w_a + w_g with white noises of power spectral densities q_a =
sigma_a^2 dt / g^2 and q_g = sigma_g^2 dt, whose stationary variance is
(k_P^2 q_a + q_g) / (2 k_P); the heading alike with the field's horizontal part in
place of g, or, without the magnetometer, a random walk growing by q_g dt per sample.
"""

import math

from ..physics import quaternion

__all__ = ['AttitudeEstimator', 'FRAMES', 'filter_step', 'initial_attitude',
           'orientation_variance']

# The rotation from ENU to each world frame: q_frame = FRAMES[frame] (x) q_enu.
_HALF = math.sqrt(0.5)
FRAMES = {'enu': quaternion.IDENTITY, 'ned': (_HALF, _HALF, 0.0, 0.0),
          'nwu': (0.0, 0.0, -_HALF, _HALF)}
ZERO = (0.0, 0.0, 0.0)
_TWO_PI = 2.0 * math.pi


def _wrap(angle):
    """Return angle (rad) in (-pi, pi], for |angle| < 3 pi."""
    if angle > math.pi:
        return angle - _TWO_PI
    if angle <= -math.pi:
        return angle + _TWO_PI
    return angle


def filter_step(q, bias, gyro, accel, mag, dt, gains, heading):
    """
    Return (q, bias, rates) after one sample of the filter (see the module docstring).

    q: the ENU estimate [x, y, z, w] (unit); bias: rad/s; gyro: rad/s; accel: non-zero
    (any unit); mag: None, or the field in the body frame (any unit, horizontal part
    non-zero); dt: s; gains: (gain k_P 1/s, bias_gain k_I 1/s^2); heading: the field's
    horizontal direction in ENU, rad from east (pi/2 - declination). rates: gyro - bias,
    rad/s.
    """
    gain, bias_gain = gains
    ax, ay, az = accel
    inverse = 1.0 / math.sqrt(ax * ax + ay * ay + az * az)
    ux, uy, uz = ax * inverse, ay * inverse, az * inverse
    vx, vy, vz = quaternion.rotate_inverse(q, (0.0, 0.0, 1.0))
    ex, ey, ez = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    if mag is not None:
        hx, hy, _ = quaternion.rotate(q, mag)
        error = _wrap(math.atan2(hy, hx) - heading)
        cx, cy, cz = quaternion.rotate_inverse(q, (0.0, 0.0, -error))
        ex, ey, ez = ex + cx, ey + cy, ez + cz
    bx = bias[0] - bias_gain * ex * dt
    by = bias[1] - bias_gain * ey * dt
    bz = bias[2] - bias_gain * ez * dt
    rx, ry, rz = gyro[0] - bx, gyro[1] - by, gyro[2] - bz
    qx, qy, qz, qw = q
    dx, dy, dz, dw = quaternion.rate(qx, qy, qz, qw, rx + gain * ex, ry + gain * ey,
                                     rz + gain * ez)
    new_q = quaternion.normalize(qx + dt * dx, qy + dt * dy, qz + dt * dz, qw + dt * dw)
    return new_q, (bx, by, bz), (rx, ry, rz)


def initial_attitude(accel, mag, heading):
    """
    Return the ENU attitude of one sample: roll and pitch from accel, yaw from mag.

    accel: non-zero; mag: None (yaw 0) or a field whose horizontal part is not zero;
    heading as in :func:`filter_step`.
    """
    ax, ay, az = accel
    roll = math.atan2(ay, az)
    pitch = math.atan2(-ax, math.sqrt(ay * ay + az * az))
    level = quaternion.from_euler(roll, pitch, 0.0)
    if mag is None:
        return level
    hx, hy, _ = quaternion.rotate(level, mag)
    return quaternion.from_euler(roll, pitch, _wrap(heading - math.atan2(hy, hx)))


def orientation_variance(gain, dt, gyro_variance, accel_variance, gravity, mag_variance=None,
                         horizontal_field=None, yaw_variance=0.0):
    """
    Return the estimate's variance per axis (rad^2): (roll, pitch, yaw) of the filter.

    gain k_P (1/s); dt (s); gyro_variance ((rad/s)^2), accel_variance ((m/s^2)^2) and
    mag_variance (T^2) of one sample, as the raw messages carry them; gravity and
    horizontal_field: |a| (m/s^2) and the field's horizontal magnitude (T); yaw_variance:
    the heading's variance so far without the magnetometer (mag_variance None), which
    grows by gyro_variance dt^2 per sample.
    """
    q_g = gyro_variance * dt
    if gain > 0.0:
        tilt = (gain * gain * accel_variance * dt / (gravity * gravity) + q_g) / (2.0 * gain)
    else:
        tilt = yaw_variance + q_g * dt
    if mag_variance is None or gain == 0.0:
        yaw = yaw_variance + q_g * dt
    else:
        yaw = (gain * gain * mag_variance * dt / (horizontal_field * horizontal_field)
               + q_g) / (2.0 * gain)
    return (tilt, tilt, yaw)


def _finite(values):
    for v in values:
        if not math.isfinite(v):
            return False
    return True


class AttitudeEstimator:
    """
    The complementary filter for one body; plain floats, no I/O.

    params: a validated :class:`~.params.EstimatorParams`. After each
    :meth:`update`: ``orientation`` (unit [x, y, z, w] in world_frame), ``rates``
    (rad/s, bias-corrected), ``bias`` (rad/s), ``variance`` (rad^2 per axis).
    Time is the caller's integer nanoseconds (a message stamp, or Simulator time): dt
    comes from the integer difference to the previous update, so stamps exactly
    step_size apart give the same dt offline and over DDS.
    """

    def __init__(self, params):
        self._params = params
        self.reset()

    @property
    def params(self):
        """Return the validated parameter set in use."""
        return self._params

    @params.setter
    def params(self, params):
        # From the next update on; the estimate and its time base stay.
        self._params = params

    @property
    def initialized(self):
        """Return True once an update set the estimate (or it started from the parameter)."""
        return self._q is not None

    @property
    def last_time_ns(self):
        """Return the time (ns) of the last update, or None before the first one."""
        return self._last_time_ns

    def reset(self):
        """Forget the estimate, the bias and the time base; start as at construction."""
        p = self._params
        self._q = None
        if not p.initialize_from_sample:
            frame = FRAMES[p.world_frame]
            self._q = quaternion.multiply(quaternion.conjugate(frame),
                                          quaternion.normalize_quaternion(
                                              p.initial_orientation))
        self.bias = ZERO
        self.rates = ZERO
        self._last_time_ns = None
        self._yaw_variance = 0.0
        self.variance = ZERO

    @property
    def orientation(self):
        """Return the estimate [x, y, z, w] in world_frame (the initial one before any)."""
        q = self._q if self._q is not None else quaternion.IDENTITY
        return quaternion.multiply(FRAMES[self._params.world_frame], q)

    def update(self, time_ns, gyro, accel, mag=None, variances=None):
        """
        Fuse one sample at time_ns; return (orientation in world_frame, rates in rad/s).

        gyro rad/s, accel m/s^2 (or g), mag T or None (None, or a zero horizontal part:
        gyro and accelerometer only); variances: the raw messages' (gyro (rad/s)^2,
        accel (m/s^2)^2, mag T^2 or None) for :attr:`variance`, or None. The first
        sample after construction or reset sets the estimate (initialize_from_sample) and
        propagates nothing; so does one whose stamp goes back or comes more than
        max_update_interval late. A sample at the time of the previous one is a repeat:
        it returns the previous estimate and changes nothing. Raises ValueError, changing
        nothing, for a non-finite value or a zero acceleration.
        """
        gx, gy, gz = gyro
        ax, ay, az = accel
        if not _finite((gx, gy, gz, ax, ay, az)):
            raise ValueError(f'non-finite sample: gyro {list(gyro)}, accel {list(accel)}')
        if ax == 0.0 and ay == 0.0 and az == 0.0:
            raise ValueError('zero acceleration: no gravity direction')
        if mag is not None and not _finite(mag):
            raise ValueError(f'non-finite magnetic field {list(mag)}')
        time_ns = int(time_ns)
        p = self._params
        last = self._last_time_ns
        if last is not None and time_ns == last:
            return self.orientation, self.rates
        heading = 0.5 * math.pi - p.declination
        if mag is not None:
            hx, hy, _ = quaternion.rotate(self._q or initial_attitude(accel, None, heading),
                                          mag)
            if hx == 0.0 and hy == 0.0:
                mag = None
        fresh = (last is None or time_ns < last
                 or time_ns - last > p.max_update_interval_ns)
        if self._q is None:
            self._q = initial_attitude(accel, mag, heading)
        if not fresh:
            dt = (time_ns - last) / 1e9
            self._q, self.bias, self.rates = filter_step(
                self._q, self.bias, (gx, gy, gz), (ax, ay, az), mag, dt, (p.gain, p.bias_gain),
                heading)
            if variances is not None:
                self._variance(dt, variances, accel, mag)
        else:
            self.rates = (gx - self.bias[0], gy - self.bias[1], gz - self.bias[2])
        self._last_time_ns = time_ns
        return self.orientation, self.rates

    def _variance(self, dt, variances, accel, mag):
        gyro_variance, accel_variance, mag_variance = variances
        horizontal = None
        if mag is not None and mag_variance is not None:
            hx, hy, _ = quaternion.rotate(self._q, mag)
            horizontal = math.sqrt(hx * hx + hy * hy)
        else:
            mag_variance = None
        gravity = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
        self.variance = orientation_variance(self._params.gain, dt, gyro_variance,
                                             accel_variance, gravity, mag_variance, horizontal,
                                             self._yaw_variance)
        if mag_variance is None:
            self._yaw_variance = self.variance[2]
