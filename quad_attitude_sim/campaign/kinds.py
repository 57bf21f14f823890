"""
The controller section of a campaign's configuration: its kind, target and parameters.

Parsed here (:func:`parse`, for :mod:`.config`), flown by :mod:`.controllers`. The kinds:
``reference`` (the package's cascade), ``python`` (``module:Class``), ``compiled``
(``module:function``), ``policy`` (an ONNX file), and the ROS 2 nodes of
:mod:`.nodes`: ``node`` (a command line, started once per vehicle) and ``node_class``
(``module:Class``, an rclpy Node class).
"""

from ..sim.params import ParameterError

__all__ = ['KEYS', 'KINDS', 'NODE_KINDS', 'SUPPORTED', 'check_output', 'observation', 'parse',
           'with_node', 'with_option']

KINDS = ('reference', 'python', 'compiled', 'policy', 'node', 'node_class')
# The kinds this version flies; the others are refused by name.
SUPPORTED = KINDS
# The kinds flown through ROS 2 controller nodes over DDS (:mod:`.nodes`).
NODE_KINDS = ('node', 'node_class')
# The controller section's keys of the controller itself (the others are the node's).
KEYS = ('kind', 'target', 'parameters', 'observation')
# A policy's observation modes (the env's: the task's, or the IMU's readings).
OBSERVATIONS = ('attitude_error', 'sensors')


def parse(section):
    """Return (kind, target, parameters) of the controller section; ParameterError if bad."""
    kind = section.get('kind', 'reference')
    if kind not in KINDS:
        raise ParameterError('controller.kind', kind, f'must be one of {", ".join(KINDS)}')
    if kind not in SUPPORTED:
        raise ParameterError('controller.kind', kind,
                             f'is not yet supported by the campaign: use one of '
                             f'{", ".join(SUPPORTED)}')
    target = section.get('target')
    parameters = section.get('parameters', {})
    observation = section.get('observation')
    if kind == 'policy':
        if observation is not None and observation not in OBSERVATIONS:
            raise ParameterError('controller.observation', observation,
                                 f'must be one of {", ".join(OBSERVATIONS)}')
        if not isinstance(target, str) or not target:
            raise ParameterError('controller.target', target,
                                 'must be the path of an ONNX file for kind policy')
        return kind, target, _parameters(parameters)
    if observation is not None:
        raise ParameterError('controller.observation', observation,
                             'is only for kind policy')
    if kind == 'node':
        if not isinstance(target, str) or not target.split():
            raise ParameterError('controller.target', target,
                                 'must be the command line of a ROS 2 node for kind node '
                                 "(e.g. 'attitude_controller --ros-args -p "
                                 "setpoint_stamped:=true')")
        if section.get('parameters') is not None:
            raise ParameterError('controller.parameters', parameters,
                                 'is not taken by a node: it gets the gains as a params file')
        return kind, target, {}
    if kind == 'reference':
        for key, value in (('target', target), ('parameters', section.get('parameters'))):
            if value is not None:
                raise ParameterError(f'controller.{key}', value,
                                     'is only for a controller of your own (kind python or '
                                     'compiled)')
        return kind, None, {}
    if not isinstance(target, str) or target.count(':') != 1 or not all(target.split(':')):
        example = {'python': 'module:Class (e.g. examples.numpy_cascade:NumpyCascade)',
                   'node_class': 'module:Class, an rclpy Node class (e.g. '
                                 'quad_attitude_sim.ros.attitude_controller:AttitudeController)',
                   'compiled': 'module:function (e.g. examples.geometric_law:law)'}[kind]
        raise ParameterError('controller.target', target,
                             f'must be {example} for kind {kind}')
    if kind == 'node_class' and section.get('parameters') is not None:
        raise ParameterError('controller.parameters', parameters,
                             'is not taken by a node: it gets the gains as parameters')
    return kind, target, _parameters(parameters)


def observation(config):
    """Return a policy's observation mode in config (a campaign Config): its controller's."""
    section = config.source.get('controller') if isinstance(config.source, dict) else None
    value = section.get('observation') if isinstance(section, dict) else None
    return value or OBSERVATIONS[0]


def _parameters(parameters):
    if not isinstance(parameters, dict) or not all(
            isinstance(name, str) and name.isidentifier() for name in parameters):
        raise ParameterError('controller.parameters', parameters,
                             'must be a mapping of names (identifiers) to sampled values')
    return parameters


def check_output(kind, output):
    """Return the controller's output, or refuse one the campaign cannot fly."""
    if kind != 'reference' and output != 'torque':
        raise ParameterError('controller.output', output,
                             'is not yet supported by the campaign for a controller of your '
                             'own: only the reference cascade allocates to the rotors in the '
                             'campaign kernel (only torque)')
    return output


def with_node(document, kind, target):
    """Return document with ``--controller-node`` (kind node) or ``-class`` in its section."""
    option = '--controller-node' + ('-class' if kind == 'node_class' else '')
    if not isinstance(target, str) or not target.strip():
        raise ParameterError(option, target, 'must be a command line' if kind == 'node'
                             else 'must be module:Class')
    document = dict(document)
    section = document.get('controller', {})
    section = dict(section) if isinstance(section, dict) else section
    if isinstance(section, dict):
        section['kind'], section['target'] = kind, target
    document['controller'] = section
    return document


def with_option(document, option):
    """Return document with ``--controller KIND:TARGET`` (or ``reference``) in its section."""
    if not isinstance(option, str) or not option:
        raise ParameterError('--controller', option, 'must be KIND or KIND:TARGET')
    kind, _, target = option.partition(':')
    document = dict(document)
    section = document.get('controller', {})
    section = dict(section) if isinstance(section, dict) else section
    if isinstance(section, dict):
        section['kind'] = kind
        section.pop('target', None)
        if target:
            section['target'] = target
    document['controller'] = section
    return document
