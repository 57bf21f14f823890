"""
Why rclpy 7.1.6's EventsExecutor never fired attitude_sim's timers: a minimal reproduction.

``python -m benchmarks.executor_repro`` runs, each in a process of
its own, an rclpy node whose only work is a 80 Hz timer, spun by the
EventsExecutor in one way, on one clock, for one second, and prints the ticks
it got and the CPU the process used. With rclpy 7.1.6 from the wheels it shows:

* ``spin()`` and ``spin_once()`` without a timeout: no tick, one core busy, on
  every clock (ROS, steady, system). The clock passed to ``create_timer`` has
  nothing to do with it.
* ``spin_once(timeout_sec=...)`` in a loop and
  ``spin_until_future_complete(future, timeout_sec=...)``: every tick (80/s).

The reason, from rclpy's source (``rclpy/src/rclpy/events_executor/``) and a
stack of the busy process: without a timeout the executor's event queue waits
on a condition variable until ``std::chrono::steady_clock::time_point::max()``.
The wheel's extension module is built for glibc 2.28, which has no
``pthread_cond_clockwait`` (its only wait is ``pthread_cond_timedwait``, on
CLOCK_REALTIME), so libstdc++'s inline ``wait_until`` converts the steady
deadline to a system-clock one, ``system_clock::now() + (max - steady_clock::now())``,
which overflows into the past: every wait times out at once, libstdc++ then sees
``steady_clock::now() < max`` and waits again, a busy loop that holds the
queue's mutex nearly all the time. The timer thread, which must take that mutex
to enqueue a due tick, starves (gdb: blocked in ``pthread_mutex_lock``). A
finite timeout gives a deadline that converts without overflow.

``ros/node_main.spin`` therefore spins the EventsExecutor only through
``spin_until_future_complete(never_done, timeout_sec=1.0)`` in a loop.
"""

import argparse
import os
import subprocess
import sys

from .common import program_path

# Ways of spinning the EventsExecutor, by name.
MODES = ('spin', 'spin_once', 'spin_once_timeout', 'spin_until_future_timeout')
CLOCKS = ('ros', 'steady', 'system')
PERIOD_S = 0.0125


def run_case(mode, clock, seconds=1.0):
    """Spin an 80 Hz timer node for seconds in a child process; return ticks and CPU %."""
    if mode not in MODES or clock not in CLOCKS:
        raise ValueError(f'mode must be one of {MODES}, clock one of {CLOCKS}')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    # The child ends itself; the kill is for a child that hangs before its report.
    child = [sys.executable, program_path('events_timer'), mode, clock, str(seconds),
             repr(PERIOD_S)]
    done = subprocess.run(child, env=env, capture_output=True, text=True,
                          timeout=seconds + 30.0)
    for line in done.stdout.splitlines():
        if line.startswith('ticks '):
            _, ticks, _, cpu = line.split()
            return {'ticks': int(ticks), 'expected': seconds / PERIOD_S,
                    'cpu_percent': float(cpu)}
    raise RuntimeError(f'executor_repro child ({mode}, {clock}) printed no report:\n'
                       f'{done.stdout}{done.stderr}')


def main(argv=None):
    """Print ticks and CPU for every way of spinning and every clock; return 0."""
    parser = argparse.ArgumentParser(prog='python -m benchmarks.executor_repro',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=1.0, help='spin time per case, s')
    args = parser.parse_args(argv)
    print(f'{"mode":<28} {"clock":<8} {"ticks":>6} {"of":>6} {"CPU %":>7}')
    for mode in MODES:
        for clock in CLOCKS:
            r = run_case(mode, clock, args.seconds)
            print(f'{mode:<28} {clock:<8} {r["ticks"]:>6} {r["expected"]:>6.0f} '
                  f'{r["cpu_percent"]:>7.1f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
