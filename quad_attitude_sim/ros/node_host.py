"""
N instances of an rclpy Node class in one process, spun by one executor.

``python -m quad_attitude_sim.ros.node_host SPEC.json``: SPEC names the class
(``target``: ``module:Class``, imported with the working directory on the path) and the
vehicles (``vehicles``: a list of ``{name, params_file}``). Each instance is made as
``Class(cli_args=['--ros-args', '-r', '__ns:=/<name>', '-p', 'use_sim_time:=true',
'--params-file', <file>])``, the arguments a command of the command form gets, so the
class takes what rclpy's Node takes (it passes them on to ``Node.__init__``). One
executor spins them all until SIGINT or SIGTERM: rclpy's EventsExecutor (N nodes' entities
in one wait set cost the SingleThreadedExecutor a rebuild per callback), or the
SingleThreadedExecutor with ``QUAD_ATTITUDE_SIM_EXECUTOR=single``.
An instance that cannot be made ends the process with status 1, naming it.
"""

import importlib
import json
import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .node_main import EVENTS_SPIN_SLICE_S

__all__ = ['main']


def _ignore(signum, frame):
    pass


def _executor():
    """Return the executor: rclpy's EventsExecutor, or SingleThreadedExecutor (env single)."""
    if os.environ.get('QUAD_ATTITUDE_SIM_EXECUTOR') == 'single':
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def load(target):
    """Return the class of module:Class (the working directory on the path)."""
    module, _, attribute = target.partition(':')
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    return getattr(importlib.import_module(module), attribute)


def main(argv=None):
    """Make the spec's nodes and spin them; return the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    with open(argv[0]) as f:
        spec = json.load(f)
    # rclpy's handlers shut the context down; spin then returns.
    signal.signal(signal.SIGINT, _ignore)
    rclpy.init(signal_handler_options=SignalHandlerOptions.ALL)
    nodes = []
    executor = _executor()
    try:
        cls = load(spec['target'])
        for vehicle in spec['vehicles']:
            nodes.append(cls(cli_args=[
                '--ros-args', '-r', f'__ns:=/{vehicle["name"]}', '-p', 'use_sim_time:=true',
                '--params-file', vehicle['params_file']]))
            executor.add_node(nodes[-1])
        if isinstance(executor, SingleThreadedExecutor):
            executor.spin()
        else:
            # rclpy's EventsExecutor must not be spun without a timeout.
            never = Future()
            while rclpy.ok():
                executor.spin_until_future_complete(never, timeout_sec=EVENTS_SPIN_SLICE_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as error:  # noqa: B902 the user's class: any failure is reported
        if rclpy.ok():
            print(f'node_host: {spec["target"]}: {type(error).__name__}: {error}',
                  file=sys.stderr)
            return 1
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
