"""
The one way this package's executables start and end an rclpy node.

A start-up problem the user must fix is one line on stderr and a non-zero exit
status (2: rclpy could not start, e.g. a malformed params file; 1: the node
refused its parameters); Ctrl-C and SIGTERM are a normal end, exit status 0,
no traceback.
"""

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions


class StartupError(Exception):
    """A start-up problem the user must fix; printed as one line, not a traceback."""


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _ignore(signum, frame):
    pass


def run(name, make_node, spin=rclpy.spin, on_interrupt=None, args=None):
    """
    Initialise rclpy, make the node, spin it, and return the process exit status.

    With on_interrupt, rclpy's own signal handlers are not installed: SIGINT and
    SIGTERM raise KeyboardInterrupt while the context is still valid, and
    on_interrupt(node) can still publish (a node that must say goodbye). Without
    it, rclpy's handlers shut the context down and wake the executor at once.
    """
    options = SignalHandlerOptions.NO if on_interrupt else SignalHandlerOptions.ALL
    if not on_interrupt:
        # rclpy's handler shuts the context down and wakes the executor, then calls the
        # Python handler it found. Python's default raises KeyboardInterrupt wherever the
        # main thread happens to be (even half-way through building an rclpy Task,
        # whose __del__ then prints a traceback at exit); a no-op leaves the end to
        # rclpy: spin returns once the context is down.
        signal.signal(signal.SIGINT, _ignore)
    try:
        rclpy.init(args=args, signal_handler_options=options)
    except Exception as error:  # noqa: B902 rcl raises its own types for bad arguments
        print(f'{name}: cannot start: {error}'.splitlines()[0], file=sys.stderr)
        return 2
    if on_interrupt:
        signal.signal(signal.SIGINT, _interrupt)
        signal.signal(signal.SIGTERM, _interrupt)
    node = None
    try:
        node = make_node()
        spin(node)
    except StartupError as error:
        print(f'{name}: cannot start: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if node is not None and on_interrupt:
            on_interrupt(node)
    except ExternalShutdownException:
        pass
    except _rclpy.RCLError:
        # A signal shut the context down while the executor was mid-wait or a callback
        # was publishing: rclpy reports that as an error, but it is the requested end.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
