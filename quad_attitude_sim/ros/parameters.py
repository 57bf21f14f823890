"""
ROS parameters of this package's nodes, declared and changed the one way.

A node hands over its specs (:class:`~..sim.params.ParameterSpec`) and the
core validator that builds its frozen parameter set:

* :func:`declare` declares every spec with a descriptor (description with
  units, read-only flag, range) and returns the validated set; a wrong type or
  a broken rule is a :class:`~.node_main.StartupError` of one line naming the
  parameter and its rule.
* :class:`RuntimeSets` validates every runtime set as a whole, as the set would
  be after the change, in the on-set callback (refused all or none, the rule as
  the reason) and hands the accepted set to the node in the post-set
  callback, so a bad value never half-applies.
* :func:`check_overrides` finds the start-up overrides (``-p``, ``--params-file``,
  ``parameter_overrides=``) that name no parameter of the node, which rclpy would
  ignore without a word. One given to this node (by ``-p``, in code, or in a params
  file section that names the node, such as ``/**/attitude_sim``) is refused: a
  :class:`~.node_main.StartupError` naming it and the closest known name. One that
  comes only from a section for every node (``/**``, or a wildcard namespace such
  as ``/uav1/*``), which may legitimately carry keys meant for other nodes, is
  logged as a warning naming it and the closest known name, and the node starts.
"""

import difflib
import re

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.parameter import Parameter

from . import node_main
from .node_main import StartupError
from ..sim.params import ParameterError

__all__ = ['check_overrides', 'declare', 'descriptor', 'RuntimeSets', 'show', 'type_name',
           'undeclared_overrides']

# Parameters that rclpy declares on every node and handles itself.
BUILTIN = ('use_sim_time',)
# Overrides rclpy reads itself: its own parameters, and QoS overrides of endpoints.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
QOS_OVERRIDES_PREFIX = 'qos_overrides.'
# --ros-args options that take a value (a value is never an option of its own).
_PARAMETER_OPTIONS = ('-p', '--param')
_PARAMS_FILE_OPTION = '--params-file'
_OTHER_VALUE_OPTIONS = ('-r', '--remap', '-e', '--enclave', '--log-level', '--log-config-file')
# Above this many known names the closest one is looked for among the likelier ones only.
_MANY_NAMES = 5000


def descriptor(spec):
    """Return the ParameterDescriptor of a spec: description, read-only, range."""
    result = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.bounds is not None:
        low, high = spec.bounds
        if isinstance(spec.default, int):
            result.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
        else:
            result.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return result


def type_name(default):
    """Name the ROS parameter type of a default, as a user must write it."""
    if isinstance(default, bool):
        return 'bool (true or false)'
    if isinstance(default, float):
        return 'double (write 1.0, not 1)'
    if isinstance(default, int):
        return 'integer'
    if isinstance(default, list) and default and all(isinstance(v, str) for v in default):
        return f'list of {len(default)} strings'
    if isinstance(default, list):
        return f'list of {len(default)} doubles (write 1.0, not 1)'
    return 'string'


def show(value):
    """Return a parameter value as YAML would show it (arrays arrive as array('d', ...))."""
    return value if isinstance(value, (str, bool, int, float)) else list(value)


def declare(node, specs, validate):
    """
    Declare every spec on node and return validate(values by name).

    Raises :class:`~.node_main.StartupError` (one line) for a value of the wrong
    type, one rclpy refuses, or one that breaks a rule of validate.
    """
    values = {}
    for spec in specs:
        # An optional spec is declared typed but unset (its value None) unless given.
        value = Parameter.Type.from_parameter_value(spec.default) if spec.optional \
            else spec.default
        try:
            values[spec.name] = node.declare_parameter(
                spec.name, value, descriptor(spec)).value
        except InvalidParameterTypeException as error:
            raise StartupError(
                f"parameter '{spec.name}' must be a {type_name(spec.default)}: {error}"
            ) from None
        except (InvalidParameterValueException, ParameterException) as error:
            raise StartupError(
                f"parameter '{spec.name}' is invalid: {error}. Rule: {spec.description}"
            ) from None
    try:
        return validate(values)
    except ParameterError as error:
        raise StartupError(str(error)) from None


class RuntimeSets:
    """
    Atomic, validated runtime parameter sets for a node.

    current() returns the node's validated parameter set (it has
    ``with_changes``); apply(old, new) is called after rclpy accepted a set,
    with the set before and the validated set after it. Every accepted change
    is logged on one line.
    """

    def __init__(self, node, current, apply):
        self._node = node
        self._current = current
        self._apply = apply
        self._pending = None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _on_set(self, parameters):
        # Validate the whole set as it would be after the change; refuse it all or none.
        ours = {p.name: p.value for p in parameters if p.name not in BUILTIN}
        try:
            self._pending = self._current().with_changes(**ours)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _post_set(self, parameters):
        # Called only after the whole set was accepted; the node uses it from now on.
        self._apply(self._current(), self._pending)
        self._node.get_logger().info(
            'parameters changed: ' + ', '.join(f'{p.name}={show(p.value)}' for p in parameters))


def undeclared_overrides(node, known=None):
    """
    Return {name: value} of the start-up overrides of node that name no parameter of it.

    known(name) says whether a name is the node's (default: declared on it); rclpy's
    own parameters and QoS overrides are never reported.
    """
    known = known or node.has_parameter
    return {name: show(parameter.value) for name, parameter in node._parameter_overrides.items()
            if name not in RCLPY_PARAMETERS and not name.startswith(QOS_OVERRIDES_PREFIX)
            and not known(name)}


def check_overrides(node, known=None, names=None, known_text=None, explain=None, argv=None):
    """
    Refuse or warn about start-up overrides that name no parameter of node; return the warned.

    known(name) says whether a name is the node's (default: declared on it); names
    are the node's names, for the closest match (default: the declared ones);
    known_text says in words what the node takes (default: names, comma-separated);
    explain(name, value) may return the node's own rule for a name it refuses with a
    reason (then no closest name is offered). argv: the process's arguments (default:
    those the node's executable started rclpy with, see :func:`node_main.arguments`).
    Raises :class:`~.node_main.StartupError` for an override given to this node;
    logs one warning per override that came only from a section for every node, and
    returns those as {name: value}.
    """
    unknown = undeclared_overrides(node, known)
    if not unknown:
        return {}
    if names is None:
        names = [n for n in node._parameters if n not in RCLPY_PARAMETERS]
    names = list(names)
    shared = _shared_only(node, unknown, node_main.arguments() if argv is None else argv)
    for name, value in unknown.items():
        if name in shared:
            continue
        rule = explain(name, value) if explain is not None else None
        if rule is None:
            rule = (f'unknown parameter of {node.get_name()}{_hint(name, names)}; known: '
                    f'{known_text or ", ".join(names)}')
        raise StartupError(str(ParameterError(name, value, rule)))
    for name in shared:
        node.get_logger().warning(
            f"parameter '{name}' (from a params file section for every node) is not a "
            f'parameter of {node.get_name()}, ignored{_hint(name, names)}')
    return {name: unknown[name] for name in shared}


def _hint(name, names):
    """Return " (did you mean 'x'?)" for the known name closest to name, or ''."""
    if len(names) > _MANY_NAMES:
        # A big fleet: its vehicle names, or its keys, are what a misspelling shares.
        head, tail = name.split('.', 1)[0], name.rsplit('.', 1)[-1]
        names = [n for n in names if n.startswith(head) or n.endswith(tail)][:_MANY_NAMES]
    close = difflib.get_close_matches(name, names, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ''


def _shared_only(node, names, argv):
    """
    Return the names among names that only params file sections for every node give.

    argv is read as rcl reads it: ``-p NAME:=VALUE`` (or ``NODE:NAME:=VALUE``) gives a
    name to this node; so does a params file section whose node name is this node's
    (``attitude_sim``, ``/attitude_sim``, ``/**/attitude_sim``, ``/uav1/attitude_sim``),
    while a section whose last name is a wildcard (``/**``, ``/uav1/*``) is for every
    node it matches. A name from nowhere in argv was given in code: addressed.
    """
    addressed, wildcard = set(), set()
    fully_qualified = node.get_fully_qualified_name()
    for option, value in _ros_options(argv):
        if option in _PARAMETER_OPTIONS:
            target, _, name = value.partition(':=')[0].rpartition(':')
            if not target or _matches(target, fully_qualified):
                addressed.add(name)
        else:
            for pattern, keys in _params_file_sections(value):
                if not _matches(pattern, fully_qualified):
                    continue
                last = pattern.rstrip('/').rsplit('/', 1)[-1]
                (wildcard if last in ('*', '**') else addressed).update(keys)
    return [name for name in names if name in wildcard and name not in addressed]


def _ros_options(argv):
    """Yield (option, value) of the -p and --params-file options in argv's --ros-args."""
    inside, i = False, 0
    argv = list(argv or ())
    while i < len(argv):
        token = argv[i]
        if token == '--ros-args':
            inside = True
        elif token == '--':
            inside = False
        elif inside and i + 1 < len(argv):
            if token in _PARAMETER_OPTIONS or token == _PARAMS_FILE_OPTION:
                yield token, argv[i + 1]
                i += 1
            elif token in _OTHER_VALUE_OPTIONS:
                i += 1
        i += 1


def _params_file_sections(path):
    """Return (node name pattern, parameter names) of each section of a params file."""
    import yaml
    try:
        with open(path) as f:
            document = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return []   # rcl read the file already; one it could not read never got here
    sections = []

    def walk(mapping, path):
        if not isinstance(mapping, dict):
            return
        for key, value in mapping.items():
            if key == 'ros__parameters' and path:
                pattern = '/' + '/'.join(str(p).strip('/') for p in path)
                sections.append((pattern, set(_flatten(value))))
            elif isinstance(value, dict):
                walk(value, path + [key])
    walk(document, [])
    return sections


def _flatten(mapping, prefix=''):
    """Yield the dotted parameter names of a nested ros__parameters mapping."""
    if not isinstance(mapping, dict):
        return
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from _flatten(value, f'{prefix}{key}.')
        else:
            yield f'{prefix}{key}'


def _matches(pattern, fully_qualified):
    """Return True when a node name pattern (rcl's: * one name, ** any) matches the node."""
    tokens = [t for t in pattern.split('/') if t]
    regex = ''.join('(/[^/]+)*' if t == '**' else '/[^/]+' if t == '*' else '/' + re.escape(t)
                    for t in tokens)
    # A relative name (``attitude_sim:`` in a file) is taken from the root, as rcl does.
    return re.fullmatch(regex, fully_qualified) is not None
