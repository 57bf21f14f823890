"""
An 80 Hz timer node spun by rclpy's EventsExecutor one way: the reproduction's child.

    python3 events_timer.py MODE CLOCK SECONDS PERIOD

MODE: spin, spin_once (both without a timeout), spin_once_timeout or
spin_until_future_timeout (a 0.1 s timeout); CLOCK: ros, steady or system, the
clock of the timer of PERIOD s. After SECONDS s of wall time prints 'ticks <n>
cpu <percent of a core>' and ends the process itself (an unbounded spin never
returns).
"""

import os
import sys
import threading
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.experimental import EventsExecutor
from rclpy.task import Future


def main(mode, clock, seconds, period):
    """Spin the timer node the given way; never returns (the reporter ends the process)."""
    rclpy.init()
    node = rclpy.create_node('executor_repro')
    ticks = [0]
    kwargs = {} if clock == 'ros' else {'clock': Clock(clock_type={
        'steady': ClockType.STEADY_TIME, 'system': ClockType.SYSTEM_TIME}[clock])}
    node.create_timer(period, lambda: ticks.__setitem__(0, ticks[0] + 1), **kwargs)
    executor = EventsExecutor()
    executor.add_node(node)

    def report():
        start_cpu = time.process_time()
        time.sleep(seconds)
        cpu = (time.process_time() - start_cpu) / seconds * 100.0
        print(f'ticks {ticks[0]} cpu {cpu:.1f}', flush=True)
        os._exit(0)

    threading.Thread(target=report, daemon=True).start()
    never = Future()
    while True:
        if mode == 'spin':
            executor.spin()
        elif mode == 'spin_once':
            executor.spin_once()
        elif mode == 'spin_once_timeout':
            executor.spin_once(timeout_sec=0.1)
        else:
            executor.spin_until_future_complete(never, timeout_sec=0.1)


if __name__ == '__main__':
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]))
