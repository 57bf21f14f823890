"""
How a simulation node's steps are timed: real time, free run, pause.

Shared by attitude_sim and fleet_sim, so that both keep time the one way:

* :class:`Pacer` owns the step timer on the steady clock (wall time, never ROS
  time: with use_sim_time a node must not wait for a /clock it publishes
  itself). At real_time_factor r it ticks every step_size / r s and takes the
  steps that are due, at most :data:`MAX_CATCH_UP_STEPS` per tick, so that a
  late tick's backlog is caught up over the next ticks; a backlog longer than
  :data:`CATCH_UP_LIMIT_NS` of wall time is given up (the pacing re-anchors and
  the simulation stays behind real time by what it gave up). At 0 it runs free,
  stepping for :data:`FREE_RUN_SLICE_NS` before yielding to the executor. It
  counts timer overruns, catch-up limit hits and the wall time given up.
* :class:`RateMeter`: the achieved real-time factor between diagnostics.
"""

import time

from rclpy.clock import Clock, ClockType

__all__ = ['BEHIND_FRACTION', 'CATCH_UP_LIMIT_NS', 'FREE_RUN_SLICE_NS', 'MAX_CATCH_UP_STEPS',
           'Pacer', 'RateMeter']

# Free run: wall time spent stepping before yielding to the executor, so that
# subscriptions and services are served at least this often.
FREE_RUN_SLICE_NS = 1_000_000
# Paced run: steps one tick may take, so that a backlog is caught up in bursts
# with the executor served between them (subscriptions, services, diagnostics).
MAX_CATCH_UP_STEPS = 16
# Paced run: the longest backlog (wall time the steps are late) that is caught up.
# A longer one (the process stopped, or starved of CPU) is given up: the pacing
# re-anchors and the simulation stays behind real time (reported in diagnostics).
CATCH_UP_LIMIT_NS = 1_000_000_000
# Achieved real-time factor below this fraction of the target counts as behind.
BEHIND_FRACTION = 0.9

_NS = 1_000_000_000


class Pacer:
    """
    The step timer of a node: advance() takes one step, step_count() counts them.

    :meth:`schedule` (re)creates the timer for a parameter set (step_ns,
    real_time_factor) and whether the node runs; ``timer_overruns`` and
    ``catch_up_limit_hits`` count what went late, ``given_up_ns`` is the wall
    time of the steps given up by re-anchoring (how far the simulation fell
    behind real time, in total).
    """

    def __init__(self, node, advance, step_count):
        self._node = node
        self._advance = advance
        self._step_count = step_count
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        self.timer_overruns = 0
        self.catch_up_limit_hits = 0
        self.given_up_ns = 0

    @property
    def scheduled(self):
        """Return True while the step timer exists (not paused, not lockstep)."""
        return self._timer is not None

    def behind(self, achieved):
        """Return True when a paced run achieves less than BEHIND_FRACTION of its target."""
        return (self._timer is not None and self._factor != 0.0
                and achieved < BEHIND_FRACTION * self._factor)

    def status(self):
        """Return the diagnostics values of the pacing: what went late and what was given up."""
        return {'timer overruns': self.timer_overruns,
                'catch-up limit hits': self.catch_up_limit_hits,
                'fell behind real time (s)': self.given_up_ns / _NS}

    def schedule(self, step_ns, real_time_factor, running=True):
        """Create the step timer for this rate (none while not running)."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        if not running:
            return
        self._step_ns, self._factor = step_ns, real_time_factor
        period = 0.0 if real_time_factor == 0.0 else step_ns / _NS / real_time_factor
        # Pacing counts steps from here: step n is due n periods after this instant.
        self._pace = (time.monotonic_ns(), self._step_count())
        self._last_tick_ns = None
        self._timer = self._node.create_timer(period, self._on_tick, clock=self._steady)

    def _on_tick(self):
        now = time.monotonic_ns()
        advance = self._advance
        if self._factor == 0.0:
            deadline = now + FREE_RUN_SLICE_NS
            advance()
            while time.monotonic_ns() < deadline:
                advance()
            return
        period_ns = self._step_ns / self._factor
        if self._last_tick_ns is not None and now - self._last_tick_ns > 2 * period_ns:
            self.timer_overruns += 1
        self._last_tick_ns = now
        start_ns, start_step = self._pace
        count = self._step_count()
        # Step n (counted from the anchor) is due n periods after it.
        backlog = int((now - start_ns) // period_ns) - (count - start_step)
        steps = min(max(1, backlog), MAX_CATCH_UP_STEPS)
        late_ns = now - start_ns - (count + 1 - start_step) * period_ns
        if backlog > steps and late_ns > CATCH_UP_LIMIT_NS:
            # Too late to catch up: take this tick's steps, give up the rest, and
            # count steps as due from here on.
            self.catch_up_limit_hits += 1
            self.given_up_ns += round((backlog - steps) * period_ns)
            self._pace = (now, count + steps)
        for _ in range(steps):
            advance()


class RateMeter:
    """The achieved real-time factor: simulated over wall seconds since :meth:`mark`."""

    def __init__(self, sim_ns):
        self.mark(sim_ns)

    def mark(self, sim_ns):
        """Measure from now and simulated time sim_ns (ns)."""
        self._mark = (time.monotonic_ns(), sim_ns)

    def achieved(self, sim_ns):
        """Return the factor from the mark to now, at simulated time sim_ns."""
        wall_ns, mark_sim_ns = self._mark
        return (sim_ns - mark_sim_ns) / max(time.monotonic_ns() - wall_ns, 1)
