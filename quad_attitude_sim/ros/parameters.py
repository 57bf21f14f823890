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
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.parameter import Parameter

from .node_main import StartupError
from ..sim.params import ParameterError

__all__ = ['declare', 'descriptor', 'RuntimeSets', 'show', 'type_name']

# Parameters that rclpy declares on every node and handles itself.
BUILTIN = ('use_sim_time',)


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
