"""
The motion-capture attitude reference: the body's attitude sampled, delayed and noisy.

A marker-based system (Vicon, OptiTrack) sees the body's markers at a frame rate of
``mocap_rate`` Hz and reports its pose some ``mocap_latency`` s later; here the body
turns about a fixed pivot at the world origin, so the pose is an attitude (position
zero). The reading is in the world frame ENU (REP 103): a vendor's Y-up axes are
converted before it, as a driver does (docs/sensing.md), so the simulator reports ENU
directly.

Per sample, four standard normals from a stream of its own (:func:`.streams.generator`
with spawn key (3,)): z, then n (three). The sample is dropped when Phi(z) <
``mocap_dropout`` (Phi the standard normal CDF: z below its quantile at the dropout, a
probability of exactly ``mocap_dropout``), and the measured attitude is::

    d_theta = mocap_noise n                 # rad, a body-frame rotation vector
    q_m = q (x) exp(d_theta / 2)            # q (x) (sin(|d|/2) d/|d|, cos(|d|/2))

so d_theta ~ N(0, sigma^2 I). The draws are the same whichever of the noise and the
dropout are on. Timing, in integer ns of simulated time: sample k (k = 1, 2, ...) is
taken on the first step at or after k / mocap_rate s, stamped with that step's time,
and delivered round(mocap_latency / step_size) steps later; a reading is the latest
sample delivered, (stamp_ns, q_m). :class:`MotionCaptureBank` is N of them as rows,
body i bit for bit the single one seeded with seed i (:class:`.streams.NormalStreams`).

Off by default (``mocap_enabled``); it then draws nothing and no other stream changes.
"""

from collections import deque
from dataclasses import dataclass
import math
from statistics import NormalDist

import numpy as np

from ..rules import _check_bool, _non_negative, _scalar, _Section, ParameterError, ParameterSpec
from ..streams import generator, NormalStreams
from ...physics import quaternion

__all__ = ['MotionCapture', 'MotionCaptureBank', 'MotionCaptureParams', 'dropout_threshold',
           'measured_attitude']

# The spawn key of the motion capture's stream.
MOCAP = (3,)

# Defaults: a Vicon or OptiTrack room tracking a small vehicle. Rate: 100 Hz, the frame
# rate Vicon and OptiTrack set-ups for robots commonly stream at (both go to several
# hundred Hz). Noise: Merriaux et al., "A Study of Vicon System Positioning Performance",
# Sensors 2017, 17(7):1591, measured a static position variability below 0.025 mm and a
# dynamic error below 2 mm; over markers 0.1 m from the body's centre a position noise
# of 0.025 mm is an attitude noise of 0.025e-3 / 0.1 = 2.5e-4 rad per axis. Latency: a
# few ms from exposure to a ROS message (the cameras' processing, the network and the
# driver); 5 ms. Dropout: none in a well-covered volume; set it for occlusions.
DEFAULT_RATE = 100.0
DEFAULT_LATENCY = 0.005
DEFAULT_NOISE = 2.5e-4


def _check_rate(value):
    return _scalar('mocap_rate', value, 'finite and > 0', lambda x: math.isfinite(x) and x > 0,
                   'Hz')


def _check_dropout(value):
    return _scalar('mocap_dropout', value, 'in [0, 1]', lambda x: 0.0 <= x <= 1.0,
                   'probability per sample')


def _check_rate_against_step(p):
    """Refuse a frame rate above the step rate: at most one sample per step."""
    if p.mocap_enabled and p.mocap_rate * p.step_size > 1.0:
        raise ParameterError('mocap_rate', p.mocap_rate,
                             f'must be at most 1 / step_size = {1.0 / p.step_size!r} Hz '
                             f'(step_size {p.step_size!r} s): one sample per step at most')


@dataclass(frozen=True)
class MotionCaptureParams(_Section):
    """The motion capture of mocap/pose: switch, frame rate, latency, noise, dropouts."""

    mocap_enabled: bool
    mocap_rate: float
    mocap_latency: float
    mocap_noise: float
    mocap_dropout: float

    SPECS = (
        ParameterSpec(
            'mocap_enabled', False,
            'Publish the motion-capture attitude reference on mocap/pose '
            '(geometry_msgs/PoseStamped in world_frame_id, ENU). Read-only.',
            read_only=True),
        ParameterSpec(
            'mocap_rate', DEFAULT_RATE,
            'Frame rate of the motion capture in Hz of simulated time: sample k is taken on '
            'the first step at or after k / mocap_rate s. Finite, > 0 and, with '
            'mocap_enabled, at most 1 / step_size.',
            bounds=(0.0, 1.0e6)),
        ParameterSpec(
            'mocap_latency', DEFAULT_LATENCY,
            'Latency in s from a sample to its delivery on mocap/pose: round(mocap_latency / '
            'step_size) steps; the message keeps the sample time as its stamp. Finite and '
            '>= 0.'),
        ParameterSpec(
            'mocap_noise', DEFAULT_NOISE,
            'Standard deviation sigma in rad of each axis of the body-frame rotation vector '
            'd_theta ~ N(0, sigma^2 I) of a sample: q_m = q (x) exp(d_theta / 2). Finite and '
            '>= 0.'),
        ParameterSpec(
            'mocap_dropout', 0.0,
            'Probability that a sample is lost (an occlusion): it is not delivered. In '
            '[0, 1].'),
    )
    CHECKS = {
        'mocap_enabled': _check_bool('mocap_enabled'),
        'mocap_rate': _check_rate,
        'mocap_latency': _non_negative('mocap_latency', 's'),
        'mocap_noise': _non_negative('mocap_noise', 'rad'),
        'mocap_dropout': _check_dropout,
    }
    COMPOSED_CHECKS = (_check_rate_against_step,)


def dropout_threshold(probability):
    """Return the z below which a sample is lost: Phi^-1(probability), -inf at 0, inf at 1."""
    if probability <= 0.0:
        return -math.inf
    if probability >= 1.0:
        return math.inf
    return NormalDist().inv_cdf(probability)


def measured_attitude(q, d_theta):
    """Return q (x) exp(d_theta / 2), normalised: q [x, y, z, w] turned by d_theta (rad, body)."""
    dx, dy, dz = d_theta
    angle = math.sqrt(dx * dx + dy * dy + dz * dz)
    if angle == 0.0:
        return tuple(q)
    s = math.sin(0.5 * angle) / angle
    turn = (s * dx, s * dy, s * dz, math.cos(0.5 * angle))
    return quaternion.normalize(*quaternion.multiply(q, turn))


class MotionCapture:
    """
    The motion capture of one body: :meth:`sample` after every step gives its reading.

    params: a :class:`~..params.SimParams` (mocap_*, step_size, noise_seed). A reading
    is (stamp_ns, q_m): the latest sample delivered, its simulated time in ns and its
    attitude [x, y, z, w] in ENU; None before the first one.
    """

    def __init__(self, params):
        self.configure(params)
        self.reset()

    def configure(self, params):
        """Follow new parameters; the seed acts at the next reset, as the other sensors'."""
        self.period_ns = round(1e9 / params.mocap_rate)
        self.delay_steps = round(params.mocap_latency / params.step_size)
        self.step_ns = params.step_ns
        self.noise = params.mocap_noise
        self.dropout = params.mocap_dropout
        self.threshold = dropout_threshold(params.mocap_dropout)
        self.seed = params.noise_seed

    def reset(self):
        """Restart the stream from the seed, the frame clock from zero, with nothing queued."""
        self._rng = generator(self.seed, MOCAP)
        self._due_ns = self.period_ns
        self._queue = deque()
        self._latest = None
        self.samples = self.dropped = 0

    def sample(self, time_ns, q, omega):
        """Take the sample due at a step ending at time_ns (attitude q); return the reading."""
        if time_ns >= self._due_ns:
            while self._due_ns <= time_ns:
                self._due_ns += self.period_ns
            z, nx, ny, nz = self._rng.standard_normal(4).tolist()
            lost = z < self.threshold
            self.samples += 1
            if lost:
                self.dropped += 1
            else:
                sigma = self.noise
                self._queue.append((time_ns + self.delay_steps * self.step_ns, time_ns,
                                    measured_attitude(q, (sigma * nx, sigma * ny, sigma * nz))))
        queue = self._queue
        while queue and queue[0][0] <= time_ns:
            _, stamp_ns, measured = queue.popleft()
            self._latest = (stamp_ns, measured)
        return self._latest

    def current(self):
        """Return the latest reading without sampling (None before the first)."""
        return self._latest


class MotionCaptureBank:
    """
    N motion captures as rows, each exactly a :class:`MotionCapture` with its own seed.

    n bodies share params (rate, latency, noise, dropout, step); each has its stream
    (:meth:`reset` seeds it) and its frame clock. :meth:`sample` is one step of every
    body, each at its own simulated time: ``stamp_ns`` (n,) int64 and ``attitude``
    (4, n) are the latest samples delivered, ``delivered`` (n,) bool says which bodies
    have one (the single sensor's None is False).
    """

    def __init__(self, n, params, block=None):
        self.n = int(n)
        self.period_ns = round(1e9 / params.mocap_rate)
        self.delay_steps = round(params.mocap_latency / params.step_size)
        self.step_ns = params.step_ns
        self.noise = params.mocap_noise
        self.threshold = dropout_threshold(params.mocap_dropout)
        self._streams = NormalStreams(self.n, 4, block, MOCAP)
        self.stamp_ns = np.zeros(self.n, dtype=np.int64)
        self.attitude = np.zeros((4, self.n))
        self.attitude[3] = 1.0
        self.delivered = np.zeros(self.n, dtype=np.bool_)
        self._due_ns = np.full(self.n, self.period_ns, dtype=np.int64)
        # Samples in flight, oldest first: (steps to go, rows, stamps, attitudes (4, k)).
        self._queue = deque()

    def reset(self, index, seeds):
        """Restart bodies index (integers, no repeats) from seeds: stream, clock, nothing due."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        self._streams.seed(index, seeds)
        self._due_ns[index] = self.period_ns
        self.delivered[index] = False
        for entry in self._queue:
            entry[1][np.isin(entry[1], index)] = -1

    def sample(self, time_ns, q, omega=None, index=None):
        """
        Take one step's samples of bodies index (all: None) at times time_ns, attitudes q.

        time_ns (n,) ns and q (4, n) are every body's (omega, the rates, is not read, as
        in :meth:`MotionCapture.sample`); the samples in flight move one step on for
        every body (a body not stepped is one about to be reset).
        """
        time_ns = np.broadcast_to(np.asarray(time_ns, dtype=np.int64), (self.n,))
        rows = np.arange(self.n) if index is None else np.asarray(index, dtype=np.int64)
        due = rows[time_ns[rows] >= self._due_ns[rows]]
        if due.size:
            self._due_ns[due] += self.period_ns
            z = self._streams.draw(due)
            kept = z[:, 0] >= self.threshold
            rows = due[kept]
            d = self.noise * z[kept, 1:4].T
            turned = np.array([measured_attitude(tuple(q[:, i]), tuple(d[:, k]))
                               for k, i in enumerate(rows.tolist())]).T.reshape(4, -1)
            self._queue.append([self.delay_steps, rows, time_ns[rows], turned])
        for entry in self._queue:
            entry[0] -= 1
        while self._queue and self._queue[0][0] < 0:
            _, rows, stamps, turned = self._queue.popleft()
            valid = rows >= 0
            rows = rows[valid]
            self.stamp_ns[rows] = stamps[valid]
            self.attitude[:, rows] = turned[:, valid]
            self.delivered[rows] = True


# The plug-in (:data:`..sensors.SENSORS`): a sensor of its own, with its topic.
NAME = 'mocap'
Params = MotionCaptureParams
IMU = False
TOPIC = 'mocap/pose'
MESSAGE = 'geometry_msgs/msg/PoseStamped'
FRAME = 'world'
FLEET_RULE = 'a sensor of attitude_sim only (fleet_sim publishes no mocap/pose)'


def on(params):
    """Return mocap_enabled of params: whether the motion capture is switched on."""
    return params.mocap_enabled


def model(params):
    """Return the motion capture of one body for params."""
    return MotionCapture(params)


def bank(n, params):
    """Return the motion captures of n bodies for params (seed each with reset)."""
    return MotionCaptureBank(n, params)


# Its observation in the environments' observation='sensors': the latest attitude
# delivered, OBSERVATION values a body, each within +-OBSERVATION_BOUND.
OBSERVATION = 4
OBSERVATION_BOUND = 1.0


def observation(bank):
    """Return a bank's (4, n) latest attitudes [x, y, z, w] delivered, zeros before the first."""
    return np.where(bank.delivered, bank.attitude, 0.0)


def stamp_ns(reading):
    """Return the simulated ns of a reading's sample."""
    return reading[0]


def fill(msg, reading):
    """Write a reading's attitude into a geometry_msgs/PoseStamped (position stays zero)."""
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = reading[1]
