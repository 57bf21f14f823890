"""
A controller of the user's flying one vehicle: the studies' ``--controller KIND:TARGET``.

The studies close their loop with :func:`..control.closed_loop.run_closed_loop` (the
interpreted simulator, with every model it has: the estimator, the rotors, the faults).
:class:`Vehicle` gives it a controller of a campaign's kind (:mod:`.kinds`) in place of
the package's :class:`~..control.controller.AttitudeController`, through the campaign's
own adapter (:mod:`.controllers`): a ``python`` class or a ``policy`` is made and
``reset`` once per run with the mapping a campaign block of one run gives it (the gains,
``parameters.NAME`` of ``--controller-parameters``, ``vehicle.NAME`` and
``controller.NAME``, ``inertia.*``, ``initial_angular_velocity.*``, ``index``, each an
array of 1), then ``update(t, attitude (1, 4), rate (1, 3), setpoint (1, 4))`` once per
sample; a ``compiled`` law is called from Python, ``law(t, x, p, s, u)``, with its state
s kept between samples. The output checks (shape, dtype) are the campaign's.

What the package's controller reports and a controller of yours does not: the rate
command and the integral are NaN; ``saturated`` is the controller's one flag for all
three axes (NaN-free: False when it gives none). A command that is not finite is held
at 0 from then on, as in a campaign (``failed_at``: the time it happened, s). With
``actuation: motors`` (the rotor studies) the torque is allocated to the rotors by the
controller's allocator (the inverse mixer and the sequential desaturation), as the
package's controller allocates its own; an axis the desaturation cut counts as
saturated.
"""

from types import SimpleNamespace

import numpy as np

from . import kinds
from ..sim.params import ParameterError

__all__ = ['Spec', 'Vehicle', 'parse_option', 'parse_parameters', 'probe']

_AXES = ('x', 'y', 'z')
_NAN3 = (float('nan'),) * 3


class Spec(SimpleNamespace):
    """A study's controller: kind, target, parameters {name: number or 3 numbers}, observation."""


def parse_option(option, parameters=None, observation=None):
    """
    Return the :class:`Spec` of ``--controller KIND:TARGET``, refused as a campaign refuses it.

    parameters: ``--controller-parameters``, a mapping of names to a number or a list of
    3 numbers (fixed values: a study samples nothing); observation: a policy's mode.
    """
    document = kinds.with_option({}, option)
    section = document['controller']
    if parameters:
        section['parameters'] = parameters
    if observation is not None:
        section['observation'] = observation
    kind, target, values = kinds.parse(section)
    if kind == 'reference' and parameters:
        raise ParameterError('--controller-parameters', parameters,
                             'is only for a controller of your own (kind python, compiled '
                             'or policy)')
    return Spec(kind=kind, target=target, parameters=parse_parameters(values),
                observation=section.get('observation') or 'attitude_error')


def parse_parameters(values):
    """Return {column: value} of fixed controller parameters; refuse a distribution."""
    out = {}
    for name, value in (values or {}).items():
        key = f'--controller-parameters {name}'
        if isinstance(value, (list, tuple)):
            if len(value) != 3 or not all(_is_number(v) for v in value):
                raise ParameterError(key, value, 'must be a number or a list of 3 numbers '
                                     '(a study samples nothing)')
            for axis, v in zip(_AXES, value):
                out[f'parameters.{name}.{axis}'] = float(v)
        elif _is_number(value):
            out[f'parameters.{name}'] = float(value)
        else:
            raise ParameterError(key, value, 'must be a number or a list of 3 numbers '
                                 '(a study samples nothing)')
    return out


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        np.isfinite(value)


def columns(spec, sim, controller):
    """Return the block of one run's {column: (1,) array} a campaign would give reset()."""
    from .controllers import parameters_of
    cols = {'index': np.zeros(1, dtype=np.int64)}
    for key in ('attitude_gain', 'rate_gain', 'rate_integral_gain', 'rate_derivative_gain'):
        for axis, value in zip(_AXES, getattr(controller, key)):
            cols[f'{key}.{axis}'] = np.array([float(value)])
    for axis, value in zip(_AXES, sim.inertia):
        cols[f'inertia.{axis}'] = np.array([float(value)])
    for axis, value in zip(_AXES, sim.initial_angular_velocity):
        cols[f'initial_angular_velocity.{axis}'] = np.array([float(value)])
    for name, value in spec.parameters.items():
        cols[name] = np.array([value])
    holder = SimpleNamespace(controller=controller, vehicle=sim, motors=False)
    return parameters_of(holder, cols)


class Vehicle:
    """A controller of the user's for one vehicle, with AttitudeController's interface."""

    def __init__(self, spec, sim, controller):
        """Make spec's controller for the vehicle sim (SimParams), with controller's values."""
        from . import controllers
        from ..control import fused
        self.spec = spec
        self._params = controller
        self._outputs = controllers._outputs
        values = columns(spec, sim, controller)
        self._law = None
        if spec.kind == 'compiled':
            module, law, names, size = controllers.load_law(spec.target)
            holder = SimpleNamespace(controller=controller, vehicle=sim, target=spec.target,
                                     motors=False)
            self._law = law
            self._p = controllers._law_parameters(holder, values, names)[0]
            self._s = np.zeros(size)
            self._inputs, self._size = fused.inputs, fused.input_size(module)
            self._u = np.zeros(3)
        else:
            made = _maker(spec)
            try:
                self._controller = made()
                self._controller.reset(values)
            except ParameterError:
                raise
            except Exception as error:
                raise ParameterError('controller.target', spec.target,
                                     f'failed in reset: {type(error).__name__}: '
                                     f'{error}') from None
        self._allocator = None
        if controller.output == 'motors':
            from ..control.allocation import Allocator
            self._allocator = Allocator.of(controller)
        from ..control.controller import normalize_quaternion
        self._normalize = normalize_quaternion
        self._setpoint = normalize_quaternion(controller.initial_attitude_setpoint)
        self.rate_command = self.integral = _NAN3
        self.saturated = (False, False, False)
        self.torque = (0.0, 0.0, 0.0)
        self.motor_commands = ()
        self.allocation = None
        self.failed_at = None
        self.reported = True

    @property
    def attitude_setpoint(self):
        """Return the attitude setpoint, a unit quaternion [x, y, z, w]."""
        return self._setpoint

    def set_attitude_setpoint(self, q):
        """Set the attitude setpoint [x, y, z, w] (normalised, as AttitudeController does)."""
        self._setpoint = self._normalize(tuple(float(v) for v in q))

    def set_rate_setpoint(self, omega):
        """Refuse: a controller of yours flies the attitude setpoint only."""
        raise ValueError(f'controller {self.spec.target} takes an attitude setpoint only')

    def update(self, time_ns, orientation, angular_velocity):
        """Return the torque command (3 floats, N m) at time_ns (ns) for the state seen."""
        t = time_ns / 1e9
        if self._law is not None:
            x = self._inputs(orientation, angular_velocity, self._setpoint, self._size)
            self._u[:] = 0.0
            cut = self._law(t, x, self._p, self._s, self._u)
            if not isinstance(cut, (bool, np.bool_)):
                raise ParameterError('controller.target', self.spec.target,
                                     f'returned {type(cut).__name__}: the law must write the '
                                     'torque into u (3,) float64 and return saturated, a '
                                     'bool')
            cut = bool(cut)
            torque = self._u.copy()
        else:
            attitude = np.array([orientation], dtype=float)
            rate = np.array([angular_velocity], dtype=float)
            setpoint = np.array([self._setpoint], dtype=float)
            torque, saturated = self._outputs(self.spec.target, self._controller.update(
                t, attitude, rate, setpoint), 1)
            torque = torque[0]
            self.reported = self.reported and saturated is not None
            cut = bool(saturated[0]) if saturated is not None else False
        if self.failed_at is None and not np.isfinite(torque).all():
            self.failed_at = t
        if self.failed_at is not None:
            torque, cut = np.zeros(3), False
        out = tuple(float(v) for v in torque)
        saturated = (cut, cut, cut)
        if self._allocator is not None:
            self.allocation = self._allocator.allocate(out, self._params.hover_thrust)
            self.motor_commands = self.allocation.speeds
            saturated = tuple(s or c for s, c in zip(saturated, self.allocation.cut))
        self.saturated = saturated
        self.torque = out
        return out


def probe(spec, sim=None, controller=None):
    """
    Refuse, before a study runs, a controller that cannot fly it (as a campaign's check).

    Makes spec's controller for sim and controller (the defaults) and updates it once at
    t = 0, level and at rest: an import, a signature, a shape or a dtype that is wrong is
    a ParameterError naming the target and what it should have given.
    """
    from ..control import params as control_params
    from ..sim import params
    sim = sim or params.defaults()
    controller = controller or control_params.controller_defaults()
    vehicle = Vehicle(spec, sim, controller)
    try:
        vehicle.update(0, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    except ParameterError:
        raise
    except Exception as error:
        raise ParameterError('controller.target', spec.target,
                             f'failed on a probe: {type(error).__name__}: '
                             f'{str(error).splitlines()[0] if str(error) else ""}') from None


def _maker(spec):
    """Return a function making spec's controller: the class, or a policy's loader."""
    if spec.kind == 'policy':
        from .policy import Policy, session
        session(spec.target, spec.observation)
        return lambda: Policy(spec.target, spec.observation)
    from .controllers import load_class
    return load_class(spec.target)
