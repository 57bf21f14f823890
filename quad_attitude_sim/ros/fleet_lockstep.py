"""
fleet_sim in lockstep: the handshake of attitude_sim, one per vehicle, one step for all.

With ``lockstep: true`` fleet_sim has no step timer. Each vehicle is offered the state
that awaits its command (its ``imu`` and the other outputs that have subscribers, the raw
IMU topics among them), stamped with the fleet's time: at start once that vehicle's imu
writer has matched a reader, again on every new match while unanswered, after a reset
and on resume. A vehicle's ``torque_cmd`` (``motor_cmd`` with the motors) is taken only
when it carries the stamp awaited and is that vehicle's first answer to it; any other is
stale (counted). The fleet steps once every vehicle that is still in its run has answered:
every vehicle's command for its current state has arrived, each matched by its stamp.

``lockstep_timeout`` (wall-clock s, since simulated time stands still in lockstep): a
vehicle that has not answered the awaited state that long after it was offered fails
its run as ``controller_timeout``. The fleet no longer waits for it or publishes it (the
batch steps it on with its held command, a state nobody reads); its status goes out on
/diagnostics (level ERROR, named after the vehicle) at once and with every diagnostics
period, and the other vehicles go on. Its ``<name>/reset`` starts its run again. The
clock of the first state (at start, after a fleet reset) starts when the first vehicle
answers it, so a fleet whose controllers are still starting waits for them. A vehicle
held by ``<name>/pause`` is not waited for either; on resume it is offered the state it
was held at, under the fleet's stamp.
"""

import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks

from . import endpoints
from .outputs import publish_raw, publish_state, raw_active
from ..sim.params import ParameterError, ParameterSpec
from ..sim.simulator import Simulator

__all__ = ['CONTROLLER_TIMEOUT', 'FleetLockstep', 'PARAMETERS', 'validate_lockstep']

CONTROLLER_TIMEOUT = 'controller_timeout'
_NS = 1_000_000_000

PARAMETERS = (
    ParameterSpec(
        'lockstep', False,
        'No timer: each vehicle is offered its state and the fleet steps once every '
        "vehicle has answered it with a torque_cmd (motor_cmd) stamped with that state's "
        'stamp; every step is offered (publish_decimation must be 1). Read-only.',
        read_only=True),
    ParameterSpec(
        'lockstep_timeout', 10.0,
        'With lockstep: wall-clock s a vehicle may take to answer the state it was offered '
        'before its run fails as controller_timeout (the others go on). Finite and > 0. '
        'Read-only.', read_only=True, bounds=(0.0, 1.0e6)),
)


def validate_lockstep(values):
    """Return (lockstep, lockstep_timeout) of values, or raise ParameterError naming one."""
    lockstep, timeout = values['lockstep'], values['lockstep_timeout']
    if not isinstance(lockstep, bool):
        raise ParameterError('lockstep', lockstep, 'must be true or false')
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (
            0.0 < timeout < float('inf')):
        raise ParameterError('lockstep_timeout', timeout, 'must be a number, finite and > 0 '
                             '(wall-clock s)')
    return lockstep, float(timeout)


class FleetLockstep:
    """The per-vehicle handshake of a FleetSim node (see the module's docstring)."""

    def __init__(self, node, timeout):
        self._node = node
        self.timeout = timeout
        n = len(node._params.names)
        self.answered = [False] * n
        self.timed_out = [False] * n
        self.stale = [0] * n
        # Vehicles whose offered state is their initial one (start, reset): not a step's.
        self._initial = [True] * n
        self._offered_ns = None      # steady ns of the offer the clock runs from
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        node.create_timer(min(0.1, timeout / 2.0), self._check_timeouts, clock=self._steady)

    def imu_events(self, index):
        """Return the PublisherEventCallbacks that offer vehicle index its state on a match."""
        return PublisherEventCallbacks(matched=lambda info, i=index: self._on_matched(i, info))

    def _on_matched(self, index, info):
        if info.current_count_change > 0 and not self._node.paused:
            self.offer(index)

    # The awaited state ------------------------------------------------------

    def awaited_ns(self):
        """Return the stamp (ns) of the state every vehicle awaits a command for."""
        node = self._node
        return node._anchor_ns + node.fleet.time_ns

    def takes(self, vehicle, msg):
        """Return True when msg answers the state vehicle awaits (first answer, right stamp)."""
        i = vehicle.index
        stamp = msg.header.stamp
        if (stamp.sec * _NS + stamp.nanosec == self.awaited_ns() and not self.answered[i]
                and not self.timed_out[i]):
            return True
        self.stale[i] += 1
        self._node.get_logger().warning(
            f'{vehicle.name}: ignored a command that answers no state awaiting one (stamp '
            f'{stamp.sec}.{stamp.nanosec:09d}); {self.stale[i]} so far',
            throttle_duration_sec=1.0)
        return False

    def answered_by(self, vehicle):
        """Record vehicle's answer; step the fleet when every vehicle in its run has one."""
        self.answered[vehicle.index] = True
        if self._offered_ns is None:
            self._offered_ns = time.monotonic_ns()
        self.step_when_answered()

    def step_when_answered(self):
        """Step the fleet (not paused) when every vehicle still in its run has answered."""
        node = self._node
        while True:
            out = self._out()
            waiting = [i for i, a in enumerate(self.answered) if not a and not out[i]]
            if node.paused or waiting or all(self._out(dropouts=False)):
                return
            node._advance()
            # Every vehicle left in an imu dropout: no state is offered, so no answer
            # will come; the fleet steps on with the held commands until an imu is back.
            if not all(self._out()):
                return

    def _out(self, dropouts=True):
        """Return per vehicle whether the fleet does not wait for it (timed out, held, dropped)."""
        out = [t or v.paused for t, v in zip(self.timed_out, self._node.vehicles)]
        last = self._node._last
        if dropouts and last is not None and last.imu_dropped is not None:
            out = [o or bool(d) for o, d in zip(out, last.imu_dropped)]
        return out

    def vehicle_paused(self, index, paused):
        """Hold a vehicle (the fleet goes on without it) or resume it (offer it its state)."""
        if paused:
            self.step_when_answered()
            return
        self.answered[index] = False
        self._offered_ns = time.monotonic_ns()
        if not self._node.paused:
            self.offer(index)

    def stepped(self):
        """After a fleet step (published by the node): every vehicle awaits anew."""
        self.answered = [False] * len(self.answered)
        self._initial = [False] * len(self._initial)
        self._offered_ns = time.monotonic_ns()

    # Offers -----------------------------------------------------------------

    def offer(self, index):
        """Publish vehicle index's awaited state again (unless its run failed or it is held)."""
        node = self._node
        if self.timed_out[index] or node.vehicles[index].paused:
            return
        if (node._last is not None and not self._initial[index]
                and node._last.imu_dropped[index]):
            return      # in an imu dropout: no state offered
        v = node.vehicles[index]
        stamp_ns = self.awaited_ns()
        stamp = node._stamp
        stamp.sec, stamp.nanosec = divmod(stamp_ns, _NS)
        v.inputs.publish_setpoint(stamp, node.fleet.time_ns - v.start_ns)
        out = v.outputs
        if not out.refresh():
            return
        raw = raw_active(out)
        if raw:
            # An estimator reads the raw IMU: every step from now on carries its sample.
            node.fleet.sample_imu = True
        if self._initial[index] or node._last is None:
            # The initial state, as a Simulator of this vehicle's parameters offers it.
            sim = Simulator(node.fleet.params.vehicles[index])
            sim.sample_imu = raw
            r = sim.current_result()
            publish_state(out, r.angular_velocity, r.angular_acceleration, r.applied_torque,
                          r.orientation, (r.measured_angular_velocity, r.gyro_variance),
                          r.kinetic_energy)
            if raw:
                publish_raw(out, r.measured_angular_velocity, r.gyro_variance,
                            r.measured_specific_force, r.accelerometer_variance,
                            r.measured_magnetic_field, r.magnetometer_variance)
            return
        # The plant's current rows (a vehicle held meanwhile kept its own), the applied
        # torque of the last step.
        result, fleet, i = node._last, node.fleet, index
        plant = fleet.plant
        publish_state(out, tuple(plant.omega[:, i].tolist()),
                      tuple(plant._acceleration[:, i].tolist()),
                      tuple(result.plant.applied_torque[:, i].tolist()),
                      tuple(plant.orientation[:, i].tolist()),
                      (tuple(fleet._measured[:, i].tolist()), result.variances(i)[0]),
                      float(plant._energy[i]))
        if raw and result.measured_specific_force is not None:
            gyro, accelerometer, magnetometer = result.variances(i)
            publish_raw(out, tuple(fleet._measured[:, i].tolist()), gyro,
                        tuple(result.measured_specific_force[:, i].tolist()), accelerometer,
                        tuple(result.measured_magnetic_field[:, i].tolist()), magnetometer)

    def offer_waiting(self):
        """Offer their state again to the vehicles that have not answered it (on resume)."""
        for i, a in enumerate(self.answered):
            if not a:
                self.offer(i)

    def resumed(self):
        """Go on after a pause: step with the answers held, or offer the state again."""
        if self._offered_ns is not None:
            self._offered_ns = time.monotonic_ns()
        self.offer_waiting()
        self.step_when_answered()

    def reset_vehicle(self, index):
        """Start vehicle index's run again: its initial state, awaited at the fleet's stamp."""
        self.answered[index] = False
        self.timed_out[index] = False
        self._initial[index] = True
        if not self._node.paused:
            self.offer(index)

    def reset_all(self):
        """Start every run again (after the node's fleet reset and re-anchoring)."""
        n = len(self.answered)
        self.answered, self.timed_out = [False] * n, [False] * n
        self._initial = [True] * n
        self._offered_ns = None
        if not self._node.paused:
            for i in range(n):
                self.offer(i)

    # Timeouts ---------------------------------------------------------------

    def _check_timeouts(self):
        node = self._node
        if node.paused or self._offered_ns is None:
            return
        if time.monotonic_ns() - self._offered_ns < self.timeout * _NS:
            return
        out = self._out()
        late = [i for i, a in enumerate(self.answered) if not a and not out[i]]
        if not late:
            return
        for i in late:
            self.timed_out[i] = True
            v = node.vehicles[i]
            node.get_logger().error(
                f'{v.name}: {CONTROLLER_TIMEOUT}: no answer within {self.timeout:g} s to the '
                f'state stamped {self.awaited_ns() / _NS:.9f}; its run failed, the fleet goes '
                f'on without it (until {v.name}/reset)')
            self._publish_status(i)
        self.step_when_answered()

    def status(self, index):
        """Return vehicle index's run status: 'running' or 'controller_timeout'."""
        return CONTROLLER_TIMEOUT if self.timed_out[index] else 'running'

    def _publish_status(self, index):
        node = self._node
        v = node.vehicles[index]
        endpoints.publish_status(
            node, node._diagnostics_pub, v.name, DiagnosticStatus.ERROR,
            f'{CONTROLLER_TIMEOUT}: no command within lockstep_timeout '
            f'({self.timeout:g} s)', v.name,
            {'run': CONTROLLER_TIMEOUT, 'stale commands': self.stale[index],
             'fleet time (s)': node.fleet.time_ns / _NS})

    def publish_statuses(self):
        """Publish the status of every vehicle whose run failed (each diagnostics period)."""
        for i, failed in enumerate(self.timed_out):
            if failed:
                self._publish_status(i)
