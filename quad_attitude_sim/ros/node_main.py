"""
The one way this package's executables start and end an rclpy node.

A start-up problem the user must fix is one line on stderr and a non-zero exit
status (2: rclpy could not start, e.g. a missing or malformed params file; 1: the node
refused its parameters); Ctrl-C and SIGTERM are a normal end, exit status 0,
no traceback.

Nodes spin in rclpy's SingleThreadedExecutor; ``QUAD_ATTITUDE_SIM_EXECUTOR=events``
selects rclpy's EventsExecutor (``rclpy.experimental``), which wakes up for less but
serves events first in, first out, so a flood of messages can delay the step timer.
rclpy 7.1.6's EventsExecutor must not be spun without a timeout (it then busy-waits
and never serves the timer; ``benchmarks/executor_repro.py`` reproduces it), so
:func:`spin` spins it in bounded slices.
"""

import os
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions


class StartupError(Exception):
    """A start-up problem the user must fix; printed as one line, not a traceback."""


# Environment variable choosing the executor: 'single' (default) or 'events'.
EXECUTOR_ENV = 'QUAD_ATTITUDE_SIM_EXECUTOR'
EXECUTORS = ('single', 'events')
# Seconds of one bounded EventsExecutor spin (see the module docstring); the loop
# around it only re-checks the context, so its length costs nothing measurable.
EVENTS_SPIN_SLICE_S = 1.0
# The arguments run() started rclpy with (None until it did), for arguments().
_arguments = None


def arguments():
    """Return the command-line arguments run() started rclpy with (sys.argv before it did)."""
    return sys.argv if _arguments is None else _arguments


def executor_kind():
    """Return the executor kind chosen by QUAD_ATTITUDE_SIM_EXECUTOR ('single' by default)."""
    kind = os.environ.get(EXECUTOR_ENV, 'single') or 'single'
    if kind not in EXECUTORS:
        raise StartupError(f'{EXECUTOR_ENV}={kind!r}: must be one of {", ".join(EXECUTORS)}')
    return kind


def spin(node, kind=None):
    """
    Spin node until its context shuts down, in the executor of executor_kind().

    The EventsExecutor is spun in slices of EVENTS_SPIN_SLICE_S s through
    spin_until_future_complete with a future that never completes: the one
    bounded call of rclpy 7.1.6's EventsExecutor that runs every ready callback
    (spin_once with a timeout returns after one).
    """
    kind = kind or executor_kind()
    if kind == 'single':
        executor = _executor_while_up(node.context, SingleThreadedExecutor)
        if executor is None:
            return
        try:
            executor.add_node(node)
            executor.spin()
        finally:
            executor.shutdown()
        return
    from rclpy.experimental import EventsExecutor
    from rclpy.task import Future
    executor = _executor_while_up(node.context, EventsExecutor)
    if executor is None:
        return
    try:
        executor.add_node(node)
        never = Future()
        while node.context.ok():
            executor.spin_until_future_complete(never, timeout_sec=EVENTS_SPIN_SLICE_S)
    finally:
        executor.shutdown()


def _executor_while_up(context, kind):
    """
    Return kind(context=context) built with SIGINT and SIGTERM held, or None if it is down.

    A signal during the node's construction shuts the context down before the spin. An
    executor built on a context that is down raises half-way through its __init__, and its
    __del__ then prints a traceback at exit (rclpy 7.1.6); held, a signal is served once
    the executor exists, and wakes it.
    """
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        return kind(context=context) if context.ok() else None
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _missing_params_file(argv):
    """
    Return the first ``--params-file`` of argv's ``--ros-args`` that cannot be read, or None.

    rcl reports a missing file as a parser error that never says it is missing; this
    check runs first so that the message names the file.
    """
    inside = False
    argv = list(argv or ())
    for i, token in enumerate(argv):
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside and token == '--params-file' and i + 1 < len(argv):
            path = argv[i + 1]
            if not (os.path.isfile(path) and os.access(path, os.R_OK)):
                return path
    return None


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _ignore(signum, frame):
    pass


def run(name, make_node, spin=spin, on_interrupt=None, args=None):
    """
    Initialise rclpy, make the node, spin it, and return the process exit status.

    With on_interrupt, rclpy's own signal handlers are not installed: SIGINT and
    SIGTERM raise KeyboardInterrupt while the context is still valid, and
    on_interrupt(node) can still publish (a node that must say goodbye). Without
    it, rclpy's handlers shut the context down and wake the executor at once.
    """
    global _arguments
    _arguments = list(sys.argv if args is None else args)
    missing = _missing_params_file(_arguments)
    if missing is not None:
        reason = ('is a directory' if os.path.isdir(missing) else
                  'cannot be read' if os.path.exists(missing) else 'no such file')
        print(f'{name}: cannot start: --params-file {missing}: {reason}', file=sys.stderr)
        return 2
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
