"""Controllers of a user's for the campaign's tests: good ones, and ones it must refuse."""

import numpy as np


class Damper:
    """A rate damper, torque = -k rate (N m), that reports no saturation."""

    def reset(self, parameters):
        """Take the gain parameters.gain (N m s), one per run."""
        self.gain = np.asarray(parameters['parameters.gain'])[:, None]

    def update(self, t, attitude, rate, setpoint):
        """Return -gain rate."""
        return -self.gain * rate


class FailsOnRun:
    """The damper with a gain of 0.002, whose torque is NaN for run 3 from t = 0.3 s."""

    def reset(self, parameters):
        """Find run 3 in the block."""
        self.bad = np.asarray(parameters['index']) == 3

    def update(self, t, attitude, rate, setpoint):
        """Return -0.002 rate, NaN for run 3 after 0.3 s."""
        torque = -0.002 * rate
        if t >= 0.3:
            torque[self.bad] = np.nan
        return torque, np.zeros(len(rate), dtype=bool)


class WrongShape:
    """Returns 4 values per run."""

    def reset(self, parameters):
        """Do nothing."""

    def update(self, t, attitude, rate, setpoint):
        """Return (N, 4)."""
        return np.zeros((len(rate), 4))


class WrongDtype:
    """Returns float32 torque."""

    def reset(self, parameters):
        """Do nothing."""

    def update(self, t, attitude, rate, setpoint):
        """Return (N, 3) float32."""
        return np.zeros((len(rate), 3), dtype=np.float32)


class WrongSignature:
    """update takes no setpoint."""

    def reset(self, parameters):
        """Do nothing."""

    def update(self, t, attitude, rate):
        """Return zeros."""
        return np.zeros((len(rate), 3))


class WrongSaturated:
    """Returns saturated as floats."""

    def reset(self, parameters):
        """Do nothing."""

    def update(self, t, attitude, rate, setpoint):
        """Return zeros and a float saturation."""
        return np.zeros((len(rate), 3)), np.zeros(len(rate))


not_a_class = 3


class RotorCascade:
    """
    The reference cascade with its allocation to the rotors, run per vehicle in Python.

    ``output: motors``: each update calls the package's own interpreted functions
    (controller.attitude_error, rate_command, rate_control, allocate_command) for each
    run, with the allocation reset() gets, and returns the 4 rotor speeds (rad/s).
    """

    NAN_RUN = None   # a run index whose speeds are NaN from t = 0.3 s, or None

    def reset(self, parameters):
        """Take each run's gains, the fixed limits and the allocation."""
        from quad_attitude_sim.control.allocation import Allocator

        def rows(name):
            return np.stack([np.asarray(parameters[f'{name}.{a}'], dtype=float)
                             for a in 'xyz'], axis=1)
        names = ('attitude_gain', 'rate_gain', 'rate_integral_gain', 'rate_derivative_gain',
                 'controller.integral_limit', 'controller.max_rate_setpoint',
                 'controller.max_torque', 'controller.inertia')
        values = [rows(name) for name in names]
        n = len(values[0])
        self.gains = [tuple(tuple(float(v) for v in value[i]) for value in values)
                      for i in range(n)]
        self.feed_forward = bool(parameters['controller.feed_forward'][0])
        self.anti_windup = bool(parameters['controller.anti_windup'][0])
        self.max_interval_ns = int(parameters['controller.max_update_interval_ns'][0])
        self.step_ns = int(parameters['vehicle.step_ns'][0])
        mixer = [[float(parameters[f'controller.allocation.{r}.{j}'][0]) for j in range(1, 5)]
                 for r in ('thrust', 'x', 'y', 'z')]
        allocator = Allocator(mixer, parameters['controller.rotor_min_speed'][0],
                              parameters['controller.rotor_max_speed'][0])
        self.allocation = (allocator.rows, allocator.columns, allocator.low, allocator.high,
                           float(parameters['controller.hover_thrust'][0]))
        self.integral = [(0.0, 0.0, 0.0)] * n
        self.last = [None] * n
        self.last_ns = None
        self.bad = np.asarray(parameters['index']) == self.NAN_RUN

    def update(self, t, attitude, rate, setpoint):
        """Return (speeds (N, 4) rad/s, saturated (N,) bool) of the cascade per run."""
        from quad_attitude_sim.control import controller
        from quad_attitude_sim.physics import quaternion
        from quad_attitude_sim.physics.primitives import hypot4
        time_ns = round(t * 1e9 / self.step_ns) * self.step_ns
        if self.last_ns is None:
            fresh, dt = True, 0.0
        else:
            fresh, dt = controller.update_timing(time_ns, self.last_ns, self.max_interval_ns)
        self.last_ns = time_ns
        rows, columns, low, high, hover = self.allocation
        n = len(rate)
        speeds, saturated = np.empty((n, 4)), np.zeros(n, dtype=bool)
        for i in range(n):
            q = tuple(float(v) for v in attitude[i])
            error = controller.attitude_error(q, hypot4(*q), tuple(float(v) for v in setpoint[i]))
            g = self.gains[i]
            command = controller.rate_command(error, quaternion.rotation_scale(error), g[0], g[5])
            omega = tuple(float(v) for v in rate[i])
            last = self.last[i] if self.last[i] is not None else omega
            switches = (self.feed_forward, self.anti_windup)
            out, integral, cut = controller.rate_control(
                (fresh, dt), command, omega, (last, self.integral[i]), g, switches)
            out, integral, cut, allocated = controller.allocate_command(
                (rows, columns, low, high, hover), (fresh, dt), command, omega,
                (last, self.integral[i]), (out, integral, cut), g, switches)
            self.integral[i], self.last[i] = integral, omega
            speeds[i] = allocated[0]
            saturated[i] = cut[0] or cut[1] or cut[2]
        if t >= 0.3:
            speeds[self.bad] = np.nan
        return speeds, saturated


class NanRotorCascade(RotorCascade):
    """The rotor cascade whose speeds are NaN for run 3 from t = 0.3 s."""

    NAN_RUN = 3


class TorqueForRotors:
    """Returns a torque (N, 3) where the rotors want 4 speeds."""

    def reset(self, parameters):
        """Do nothing."""

    def update(self, t, attitude, rate, setpoint):
        """Return (N, 3)."""
        return np.zeros((len(rate), 3))
