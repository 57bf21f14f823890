"""
rclpy's own floors for ``make bench``: bare rclpy processes measured beside attitude_sim.

Each floor is a separate process doing the least rclpy work that the node's
figure involves, spun exactly as the node is spun (``ros/node_main.spin``, so
the same executor), on the same ROS domain, measured by the same probe:

* publish floor: a node whose only work is publishing, in the node's own free-run
  slice loop (a zero-period timer whose callback publishes back to back for
  ``FREE_RUN_SLICE_NS`` and then yields to the executor), either 1 Vector3Stamped
  per iteration or the node's 5 messages (Vector3Stamped x3, Imu, Float64),
  published as the node publishes them, through the publisher's handle. Each
  iteration stamps its messages with iteration x step_size, so the probe counts
  iterations from stamps exactly as it counts the node's steps. It includes what
  the node's free run must do besides stepping: stamp, publish, serve the
  executor every slice. With a period, one iteration per tick of a steady timer
  instead: the CPU a paced node needs to publish one message a step to a
  subscriber in another process.
* publish floor without an executor: the same iterations back to back, the
  executor never spun: rclpy's cheapest way to publish, by a node that serves
  nothing (no subscription, service or timer could ever run). Against it the
  node's free run shows what the executor and the simulation cost together.

Each publish floor also reports its process's CPU (percent of a core, all
threads) and its iterations per CPU second: on a shared machine a process's share
of a core changes from one measurement to the next, and the wall rate with it,
while the cost of an iteration in CPU seconds changes much less.
* timer floor: a node whose only work is an empty callback of a steady-clock
  timer at a given period (CPU percent of a core, all threads); also in rclpy's
  SingleThreadedExecutor (``rclpy.spin``), the floor a default rclpy node has.

The node's figure divided by its floor is the ratio that ``bench.py`` prints and
that the node's targets are written in.
"""

import math
import time

from geometry_msgs.msg import Vector3Stamped
from quad_attitude_sim.ros.attitude_sim import FREE_RUN_SLICE_NS
from quad_attitude_sim.ros.qos import QOS
from quad_attitude_sim.ros.testing import NodeProcess
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from .common import (machine_load, probe_node, program, stamp_ns_of_raw, stats,
                     STEP_NS, steps_between, unique_namespace)

# The node's five outputs, in the order attitude_sim publishes them.
FIVE_TOPICS = (('angular_velocity', Vector3Stamped), ('angular_acceleration', Vector3Stamped),
               ('applied_torque', Vector3Stamped), ('imu', Imu), ('kinetic_energy', Float64))


def bench_publish_floor(domain, topics, warmup_s, windows, window_s, period_s=0.0,
                        executor=True):
    """
    Return iterations per wall second of a bare node publishing topics each iteration.

    period_s 0.0 is the free-run slice loop, else one iteration per timer tick;
    executor=False: no executor at all, iterations back to back. topics is a tuple
    of (name, message class) of FIVE_TOPICS; the probe subscribes to all of them and
    counts iterations from the first one's stamps. Also the process's CPU (percent
    of a core, all threads) and iterations per CPU second of it.
    """
    arrivals, counts = [], {}

    def on_first(data):
        arrivals.append((time.monotonic_ns(), stamp_ns_of_raw(data)))

    def counter(topic):
        counts[topic] = 0

        def count(_):
            counts[topic] += 1
        return count

    command = program('publish_floor', ','.join(f'{name}:{cls.__name__}' for name, cls in topics),
                      '--step-ns', str(STEP_NS), '--slice-ns', str(FREE_RUN_SLICE_NS),
                      '--period', repr(float(period_s)), *(() if executor else ('--no-executor',)))
    namespace = unique_namespace(f'publish_floor_{len(topics)}')
    with NodeProcess(command=command, namespace=namespace,
                     domain=domain) as node, probe_node(domain, namespace) as probe:
        node.wait_for('ready')
        (first, first_type), rest = topics[0], topics[1:]
        probe.node.create_subscription(first_type, first, on_first, QOS, raw=True)
        for topic, msg_type in rest:
            probe.node.create_subscription(msg_type, topic, counter(topic), QOS, raw=True)
        probe.spin_until(lambda: arrivals and all(counts.values()), 30.0, 'floor topics', node)
        load = machine_load()
        probe.spin_for(warmup_s)
        marks, cpu = [time.monotonic_ns()], [node.cpu_seconds()]
        for _ in range(windows):
            probe.spin_for(window_s)
            marks.append(time.monotonic_ns())
            cpu.append(node.cpu_seconds())
        rates = [steps_between(arrivals, a, b)[0] / ((b - a) / 1e9)
                 for a, b in zip(marks, marks[1:])]
        wall = (marks[-1] - marks[0]) / 1e9
        cpu_s = cpu[-1] - cpu[0]
        iterations = steps_between(arrivals, marks[0], marks[-1])[0]
        return {'iterations_per_s': stats(rates), 'topics': [t for t, _ in topics],
                'node_cpu_percent': cpu_s / wall * 100.0,
                'iterations_per_cpu_s': iterations / cpu_s if cpu_s > 0 else math.nan,
                'executor': executor, 'load_at_start': load, 'load_at_end': machine_load()}


def bench_timer_floor(domain, period_s, warmup_s, seconds, executor=None):
    """
    Return the CPU percent of a bare node doing nothing but an empty timer of period_s.

    executor: None spins it as the node is spun; 'single' in the SingleThreadedExecutor.
    """
    command = program('timer_floor', '--period', repr(float(period_s)),
                      *(('--executor', executor) if executor else ()))
    with NodeProcess(command=command, namespace=unique_namespace('timer_floor'),
                     domain=domain) as node:
        node.wait_for('ready')
        time.sleep(warmup_s)
        start, cpu = time.monotonic(), node.cpu_seconds()
        time.sleep(seconds)
        if not node.alive():
            raise RuntimeError(f'timer floor node ended early:\n{node.log_tail()}')
        return {'cpu_percent': (node.cpu_seconds() - cpu) / (time.monotonic() - start) * 100,
                'seconds': seconds, 'period_s': period_s, 'executor': executor or 'as the node'}
