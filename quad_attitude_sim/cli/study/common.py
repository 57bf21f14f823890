"""
The studies' set-ups and what they share: constants, Setup, Result, the run and CSV helpers.

Constants carry their units and sources; the set-ups are the study notebook's
(``shared/reference/FIGURES.md``) unless a comment says otherwise.
"""

import csv
from dataclasses import dataclass, field
import math
import os
import time

import numpy as np

from .. import figures
from ...physics import integrate
from ...sim import profiles

# The study notebook's set-up (FIGURES.md, "Set-ups behind the images").
STUDY_OMEGA0 = (1.0, -2.0, 0.5)            # rad/s
STUDY_INERTIA = (0.002, 0.002, 0.004)      # kg m^2
STUDY_STEP = 0.01                          # s
CONVERGENCE_TORQUE = (0.1, -0.1, 0.05)     # N m
CONVERGENCE_STEPS = (0.2, 0.1, 0.05, 0.025, 0.0125)  # s
CONVERGENCE_REFERENCE_STEP = 1e-5          # s
ERROR_CRITERION = 1e-3                     # rad/s, the study's accuracy criterion
CONTROL_TORQUES = (0.01, 0.05, 0.1)        # N m, T in tau = [T, -T, T/2]
SENSITIVITY_JX = (0.001, 0.002, 0.004)     # kg m^2
SENSITIVITY_TORQUE = (0.1, 0.0, 0.0)       # N m
# The time series is new work (the study does not show it): the study's
# phase-shifted sinusoid at its profile defaults, from only omega_z non-zero
# (omega_z = 0.5 rad/s, the study's omega0 z component).
TIMESERIES_OMEGA0 = (0.0, 0.0, 0.5)        # rad/s
DURATIONS = {                              # s
    'convergence': 1.0,
    'stability': 5.0,
    'control-authority': 2.0,
    'sensitivity': 2.0,
    'disturbance': 2.0,
    'timeseries': 10.0,
    'closed-loop': 5.0,
    'rejection': 4.0,
    'fidelity': 10.0,
    'allan': 20000.0,
    'estimation': 2000.0,
    'motor-saturation': 5.0,
    'faults': 6.0,
}
# Closed loop: 30 degree steps of roll, then pitch, then yaw, 1.5 s each, from rest.
STEP_ANGLE = math.radians(30.0)            # rad
STEP_TIMES = (0.5, 2.0, 3.5)               # s
# The small-signal sweep for the bandwidth: a 1 degree sine on one axis's setpoint.
SWEEP_AMPLITUDE = math.radians(1.0)        # rad
SWEEP_FREQUENCIES = tuple(float(f) for f in np.round(np.logspace(-1.0, 1.0, 41), 6))  # Hz
SWEEP_SETTLE = 1.5                         # s before the fit, for the transient to die out
SWEEP_PERIODS = 3                          # whole periods fitted (at least 1 s of them)
# Rejection: a constant disturbance torque from 0.5 s on (N m; about a fifth of the
# torque authority on x and y, a tenth on z).
REJECTION_CONSTANT = (0.02, -0.02, 0.01)
REJECTION_START = 0.5                      # s
RECOVERY_BAND = math.radians(1.0)          # rad
# The fidelity models as the fidelity and allan studies set them. The gyro: an MPU-6000's
# rate noise spectral density, 0.005 deg/s/sqrt(Hz) (InvenSense MPU-6000 datasheet), and
# the bias random walk of the RotorS / PX4 SITL Gazebo IMU plugin's default (ADIS16448),
# 2 * 4 deg/h/sqrt(h) = 3.88e-5 rad/s^2/sqrt(Hz). The lag: a small quadrotor motor and
# propeller's time constant. Turbulence: 10 % of the torque limit, correlated over 0.2 s.
FIDELITY_LAG = 0.02                                     # s
MPU6000_NOISE_DENSITY = math.radians(0.005)             # rad/s/sqrt(Hz)
ROTORS_BIAS_RANDOM_WALK = 2.0 * math.radians(4.0) / 3600.0   # rad/s^2/sqrt(Hz)
FIDELITY_TURBULENCE = {'profile': 'turbulence', 'sigma': [0.01, 0.01, 0.01],
                       'correlation_time': [0.2, 0.2, 0.2], 'seed': 1}   # N m, s
FIDELITY_SEED = 1
FIDELITY_TORQUE_WINDOW = 2.0                            # s shown in the torque figure
# Closed loop: the hold after the last step (yaw at 3.5 s, settled within 2 % by 4.4 s),
# from which the error to the setpoint is what the models leave.
FIDELITY_HOLD_FROM = 5.0                                # s
# Allan deviation: cluster sizes, log-spaced, up to a twentieth of the record (20 clusters).
ALLAN_POINTS_PER_DECADE = 8
ALLAN_MIN_CLUSTERS = 20
# Steps (times bodies) above which a run reports its progress.
PROGRESS_STEPS = 20_000
# Rotors: directions per plane section of the torque polytope; the collective thrusts
# drawn, as multiples of the hover thrust; the fault study's motor and time.
POLYTOPE_DIRECTIONS = 720
POLYTOPE_THRUSTS = (1.0, 1.5)
FAULT_MOTOR = 3                            # front left, CW (PX4 numbering)
FAULT_TIME = 1.0                           # s
FAULT_EFFICIENCY = 0.5

EPS = np.finfo(float).eps


class SetupError(Exception):
    """A set-up the study cannot run; printed as one line."""


@dataclass(frozen=True)
class Setup:
    """
    One study's inputs; None means the study's own default.

    inertia in kg m^2, step_size in s, omega0 in rad/s, duration in s,
    max_angular_velocity in rad/s (None: no rate clamp), torques in N m
    (control authority), jx in kg m^2 (sensitivity), profile a
    :class:`~.profiles.Profile` (timeseries torque; disturbance gust).
    """

    out: str = 'out'
    inertia: tuple = STUDY_INERTIA
    step_size: float = STUDY_STEP
    omega0: tuple = None
    duration: float = None
    max_angular_velocity: tuple = None
    torques: tuple = CONTROL_TORQUES
    jx: tuple = SENSITIVITY_JX
    profile: object = None
    gust: object = None
    progress: object = None   # a stream for progress lines, or None for quiet
    node_params: object = None   # closed loop: attitude_sim's SimParams (None: defaults)
    controller: object = None    # closed loop: ControllerParams (None: the defaults)
    # Gyro (N in rad/s/sqrt(Hz), B in rad/s^2/sqrt(Hz)) for the fidelity and allan studies.
    gyro: tuple = (MPU6000_NOISE_DENSITY, ROTORS_BIAS_RANDOM_WALK)
    open_loop: bool = False      # fidelity: the time series' open loop, not the closed loop
    # closed-loop, rejection, estimation, faults: a controller of the user's
    # (campaign.single.Spec of --controller KIND:TARGET), None for the package's own.
    flown: object = None


@dataclass
class Result:
    """What one study produced: summary lines, key numbers, files written."""

    name: str
    title: str
    summary: list = field(default_factory=list)
    numbers: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)
    csv: list = field(default_factory=list)

    def report(self):
        """Return the printed summary: title, summary lines and the files written."""
        lines = [f'{self.name}: {self.title}'] + [f'  {s}' for s in self.summary]
        lines += [f'  wrote {p}' for p in self.figures + self.csv]
        return '\n'.join(lines)


# Helpers ------------------------------------------------------------------

def _vec(v):
    return profiles.describe_vector(v)


def _clamp_text(setup):
    if setup.max_angular_velocity is None:
        return 'no rate clamp'
    return f'rate clamp +-{_vec(setup.max_angular_velocity)} rad/s'


def _steps(duration, h, what='duration'):
    """Return duration / h as an integer step count, or raise if it is not whole."""
    n = round(duration / h)
    if n < 1 or abs(n * h - duration) > 1e-9 * max(duration, h):
        raise SetupError(f'{what} {duration:g} s is not a whole number (>= 1) of steps of '
                         f'{h:g} s')
    return n


class _Progress:
    """
    Wrap a torque (constant or callable) as a callable that reports progress.

    simulate() evaluates torque(t) at every step's stage times, so t tells how
    far the run is. A constant torque passed as a callable gives the same bits
    as the zero-order hold (the same three values at every stage).
    """

    def __init__(self, torque, t0, t_end, label, stream):
        self._torque = torque
        self._constant = None if callable(torque) else np.asarray(torque, dtype=float)
        self._t0, self._span = t0, t_end - t0
        self._label, self._stream = label, stream
        self._next = 0.1
        self._started = time.monotonic()

    def __call__(self, t):
        if (t - self._t0) >= self._next * self._span:
            elapsed = time.monotonic() - self._started
            print(f'  {self._label}: {round(100 * self._next)} % ({elapsed:.1f} s)',
                  file=self._stream, flush=True)
            self._next += 0.1
        return self._constant if self._constant is not None else self._torque(t)


def _simulate(setup, omega0, inertia, torque, h, steps, label):
    """Run rigid_body.simulate, with progress lines when the run is long."""
    shape = np.broadcast_shapes(np.shape(omega0), np.shape(inertia),
                                (3,) if callable(torque) else np.shape(torque))
    bodies = shape[0] if len(shape) == 2 else 1
    if setup.progress is not None and steps * bodies > PROGRESS_STEPS:
        torque = _Progress(torque, 0.0, steps * h, label, setup.progress)
    if bodies > 1:
        # N bodies step in the compiled kernel: compiled (once, announced) before the run.
        from ...physics import compiled
        compiled.prepare([compiled.rk4_signature()], progress=setup.progress is not None)
    return integrate.simulate(omega0, inertia, torque, h, steps,
                              max_angular_velocity=setup.max_angular_velocity)


def _write_csv(path, columns):
    """Write columns [(header with unit, 1-D array)] to path with full precision."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    headers = [name for name, _ in columns]
    data = np.column_stack([np.asarray(values, dtype=float) for _, values in columns])
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(headers)
        writer.writerows([repr(float(v)) for v in row] for row in data)
    return path


def _omega_columns(omega, suffix=''):
    return [(f'omega_{a}{suffix} [rad/s]', omega[:, i]) for i, a in enumerate(figures.AXES)]


def _setup_line(setup, omega0, extra=''):
    return (f'omega0 = {_vec(omega0)} rad/s, J = {_vec(setup.inertia)} kg m$^2$, '
            f'RK4 h = {setup.step_size:g} s{extra}, {_clamp_text(setup)}')


def _out(setup, name):
    return os.path.join(setup.out, name)


# The studies that fly a controller of the user's (--controller KIND:TARGET).
USER_CONTROLLER_STUDIES = ('closed-loop', 'rejection', 'estimation', 'faults')


def _maker(setup):
    """Return make(sim, controller) -> the controller run_closed_loop flies, or None."""
    if setup.flown is None:
        return None
    from ...campaign.single import Vehicle
    return lambda sim, controller: Vehicle(setup.flown, sim, controller)


def _flown_line(setup):
    """Return the summary line naming a controller of the user's ('' for the package's)."""
    spec = setup.flown
    if spec is None:
        return ''
    mode = f', observation {spec.observation}' if spec.kind == 'policy' else ''
    return (f'controller: {spec.kind} {spec.target}{mode} (--controller); its rate command '
            'and integral are not reported (NaN), its saturation is one flag for the three '
            'axes')


def _failed_lines(setup, flown):
    """Return summary lines for the user's controllers of runs that failed or gave no cut."""
    lines = []
    for label, vehicle in flown.items():
        if vehicle is None:
            continue
        if vehicle.failed_at is not None:
            lines.append(f'{label}: the controller returned a non-finite torque at t = '
                         f'{vehicle.failed_at:g} s: its command is 0 from then on '
                         '(controller_failed)')
        if not vehicle.reported:
            lines.append(f'{label}: the controller does not return saturated: time in '
                         'saturation is not known (NaN)')
    return lines
