"""
A trained policy as a campaign's controller (``controller.kind: policy``): an ONNX file.

The policy maps the attitude environment's observation to its action, with the env
task's conventions (:mod:`..envs.task`, :mod:`..envs.attitude`). Its observation mode
(``controller.observation``):

* ``attitude_error`` (the default): (9,) float32 ``[e (3), omega (3), the last applied
  action (3)]``, e = 2 sign(w_e) vec(setpoint^* (x) q) the error vector of the attitude
  from its setpoint, omega the gyro's reading (rad/s, body);
* ``sensors``: (16,) float32 ``[f / g (3), m / |m_world| (3), omega (3), the last
  applied action (3), setpoint (4)]``, the env's ``observation='sensors'``: the
  accelerometer's specific force over gravity and the magnetometer's field over its
  norm, both the noise-free readings of the attitude the controller is given (the IMU
  at the pivot; the env's own sensor truths, ``AccelerometerBank.truth`` and
  ``MagnetometerBank.truth``), the gravity and the field ``vehicle.gravity`` and
  ``vehicle.magnetic_field`` (or a run's ``magnetic_field.*`` columns, when the campaign
  samples them).

The action (3,) float32 is clipped to [-1, 1] as Stable-Baselines3's
``predict(deterministic=True)`` gives it, times the vehicle's ``max_torque`` (N m). An
action cut by the clip counts as saturated. The file's first output is taken as the
deterministic action (the mean of a Gaussian policy, as an SB3 export gives it).

onnxruntime runs it on the CPU with ``intra_op_num_threads=1``, imported only here. The
campaign flies it as a ``python`` controller (:mod:`.controllers`): a block's update
is one batched inference of its N runs, so a run is replayed by running its block again.
"""

import numpy as np

from .kinds import OBSERVATIONS
from ..sim.params import ParameterError

__all__ = ['OBSERVATIONS', 'Policy', 'session']

# The observation's size of each mode (envs.attitude: the task's, and SENSOR_OBSERVATION_SIZE).
SIZES = {'attitude_error': 9, 'sensors': 16}
OBSERVATION = SIZES['attitude_error']
ACTION = 3


def _spaces(observation):
    return (f"the env task's observation Box(({SIZES[observation]},), float32) and action "
            f'Box(-1, 1, ({ACTION},), float32) (observation {observation})')


def session(path, observation='attitude_error'):
    """Return an onnxruntime session of the ONNX file path (one thread), its spaces checked."""
    try:
        import onnxruntime
    except ImportError as error:
        raise ParameterError('controller.kind', 'policy',
                             f'needs onnxruntime (pip install onnxruntime): {error}') from None
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    try:
        run = onnxruntime.InferenceSession(str(path), options,
                                           providers=['CPUExecutionProvider'])
    except Exception as error:
        raise ParameterError('controller.target', str(path),
                             f'is not an ONNX model onnxruntime can load: '
                             f'{str(error).splitlines()[0]}') from None
    inputs, outputs = run.get_inputs(), run.get_outputs()
    shape_in = inputs[0].shape if inputs else None
    shape_out = outputs[0].shape if outputs else None
    if len(inputs) != 1 or inputs[0].type != 'tensor(float)' or len(shape_in) != 2 or \
            shape_in[1] != SIZES[observation] or not outputs or len(shape_out) != 2 or \
            shape_out[1] != ACTION:
        described = (', '.join(f'{i.name} {i.shape} {i.type}' for i in inputs) + ' -> '
                     + ', '.join(f'{o.name} {o.shape} {o.type}' for o in outputs))
        raise ParameterError('controller.target', str(path),
                             f'has the spaces {described}; they must be '
                             f'{_spaces(observation)} (input (batch, {SIZES[observation]}) '
                             f'float, first output (batch, {ACTION}))')
    return run


class Policy:
    """The policy of an ONNX file for a block of N runs, as a python controller."""

    def __init__(self, path, observation='attitude_error'):
        """Load the ONNX file path (refused, naming both spaces, if they do not match)."""
        self._session = session(path, observation)
        self._input = self._session.get_inputs()[0].name
        self._path = path
        self._observation = observation

    def reset(self, parameters):
        """Take the block's max_torque (N m), gravity and field; the last action is 0."""
        self._scale = np.stack([np.asarray(parameters[f'vehicle.max_torque.{a}'], float)
                                for a in 'xyz'], axis=1)
        n = len(self._scale)
        self._last = np.zeros((n, ACTION), dtype=np.float32)
        if self._observation == 'sensors':
            from ..sim import sensors
            self._gravity = float(np.asarray(parameters['vehicle.gravity'])[0])
            self._accelerometers = sensors.AccelerometerBank(n, gravity=self._gravity)
            name = 'magnetic_field' if 'magnetic_field.x' in parameters else \
                'vehicle.magnetic_field'
            field = np.stack([np.asarray(parameters[f'{name}.{a}'], float) for a in 'xyz'])
            # One field for the block, or each run's own: the truth of each run's rows.
            self._fields = field
            self._norms = np.sqrt(np.sum(field * field, axis=0))
            self._norms[self._norms == 0.0] = 1.0

    def observe(self, attitude, rate, setpoint):
        """Return the env task's observation (N, 9), or (N, 16) with sensors, float32."""
        if self._observation == 'sensors':
            return self._sensors(attitude, rate, setpoint)
        sx, sy, sz, sw = (-setpoint[:, 0], -setpoint[:, 1], -setpoint[:, 2], setpoint[:, 3])
        qx, qy, qz, qw = attitude.T
        error = np.stack([sw * qx + sx * qw + sy * qz - sz * qy,
                          sw * qy - sx * qz + sy * qw + sz * qx,
                          sw * qz + sx * qy - sy * qx + sz * qw], axis=1)
        w = sw * qw - sx * qx - sy * qy - sz * qz
        error *= np.where(w < 0.0, -2.0, 2.0)[:, None]
        return np.concatenate([error, rate, self._last], axis=1).astype(np.float32)

    def _sensors(self, attitude, rate, setpoint):
        """Return the env's sensors observation (N, 16) float32 of the noise-free readings."""
        from ..sim import sensors
        q = np.ascontiguousarray(attitude.T)
        force = self._accelerometers.truth(q, None, None) / self._gravity
        if np.all(self._fields == self._fields[:, :1]):
            field = sensors.MagnetometerBank(len(q[0]), field=self._fields[:, 0]).truth(q)
        else:
            field = np.concatenate([sensors.MagnetometerBank(1, field=self._fields[:, i]).truth(
                q[:, i:i + 1]) for i in range(q.shape[1])], axis=1)
        o = np.concatenate([force.T, (field / self._norms).T, rate, self._last, setpoint],
                           axis=1).astype(np.float32)
        # Nothing non-finite is observed: a diverged vehicle observes zeros (as the env's).
        o[~np.isfinite(o).all(axis=1)] = 0.0
        return o

    def update(self, t, attitude, rate, setpoint):
        """Return (torque (N, 3) N m, saturated (N,)): the clipped action times max_torque."""
        action = self._session.run(None, {self._input: self.observe(attitude, rate,
                                                                    setpoint)})[0]
        action = np.asarray(action)
        if action.shape != self._last.shape:
            raise ParameterError('controller.target', str(self._path),
                                 f'gave an action of shape {action.shape}, not '
                                 f'{self._last.shape}: {_spaces(self._observation)}')
        clipped = np.clip(action, -1.0, 1.0)
        self._last = clipped.astype(np.float32)
        saturated = (np.abs(action) > 1.0).any(axis=1)
        return clipped.astype(np.float64) * self._scale, saturated
