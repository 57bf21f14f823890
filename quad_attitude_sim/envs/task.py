"""
The attitude-tracking task for N vehicles as rows: action, plant step, observation, reward.

The task of :mod:`.attitude`'s environments, per vehicle (plain Python, compiled over the
rows here with the plant step of :mod:`..sim.plant`, so a vehicle steps bit for bit as a
Simulator with the same models):

* the torque is the action clipped to [-1, 1] (NaN stays NaN) times ``max_torque``,
  saturated to ``max_torque`` (:func:`..sim.plant.saturate`), plus the disturbance;
* one zero-order-hold RK4 step with the rate clamp at ``limit``;
* observation (9,) float32: ``[e (3), omega (3), applied action (3)]`` with e
  :func:`..physics.quaternion.error_vector` of the attitude from its setpoint; all
  zero for a vehicle whose state is not finite;
* reward: -(w_e |e|^2 + w_omega |omega|^2 + w_u |u|^2), and on termination the
  penalty times the steps left until ``max_steps`` more;
* terminated: the state is not finite, or the rate clamp holds an axis (|omega_k| >=
  limit_k); truncated: ``max_steps`` steps taken.

A vehicle whose ``active`` flag is False (the NEXT_STEP auto-reset: its state was just
reset) is not advanced, has action 0, reward 0 and no termination.

With the rotors (actuation motors) the action is 4 values, each clipped to [-1, 1] and
mapped linearly onto the rotor's speed range, w_c = w_min + (u + 1) / 2 (w_max - w_min)
(:func:`rotor_command`), and the observation's last part is those 4 values (10 in all).

Rows: omega (3, N) rad/s, orientation and setpoint (4, N) [x, y, z, w], inertia (3, N)
kg m^2, action (N, 3), the models' rows as in :func:`..physics.compiled.rk4_model_rows`.
"""

import math
from typing import NamedTuple

import numba
import numpy as np

from ..physics import compiled, quaternion
from ..physics.compiled import quaternion_of, row4
from ..sim import batch as plant_batch

__all__ = ['Episode', 'OBSERVATION_SIZE', 'ROTOR_OBSERVATION_SIZE', 'Task', 'command',
           'compile_signatures', 'observe_rows', 'reward', 'rotor_command', 'signatures',
           'step_rows']

OBSERVATION_SIZE = 9
ROTOR_OBSERVATION_SIZE = 10


def command(u, active):
    """Return the action u clipped to [-1, 1] (NaN stays NaN), or 0 for an idle vehicle."""
    if not active:
        return 0.0
    if u > 1.0:
        return 1.0
    if u < -1.0:
        return -1.0
    return u


def rotor_command(u, low, high):
    """Return the rotor speed (rad/s) of a clipped action u in [-1, 1] on [low, high]."""
    return low + 0.5 * (u + 1.0) * (high - low)


def reward(error, omega, action, weights):
    """Return the cost-based reward -(w0 |e|^2 + w1 |omega|^2 + w2 |u|^2) of one step."""
    ex, ey, ez = error
    wx, wy, wz = omega
    ux, uy, uz = action
    return -(weights[0] * (ex * ex + ey * ey + ez * ez)
             + weights[1] * (wx * wx + wy * wy + wz * wz)
             + weights[2] * (ux * ux + uy * uy + uz * uz))


compiled.jitable(command, reward, rotor_command)


class Task(NamedTuple):
    """The task's rules of N vehicles: setpoint, action, reward weights, episode length."""

    setpoint: np.ndarray     # (4, N) [x, y, z, w]
    action: np.ndarray       # (N, 3) in [-1, 1], or (N, 4) with the rotors
    active: np.ndarray       # (N,) bool: False for a vehicle just reset (not advanced)
    max_torque: np.ndarray   # (3,) N m, the action's scale
    limit: np.ndarray        # (3,) rad/s, the termination bound (and the rate clamp)
    weights: np.ndarray      # (3,) of the reward
    penalty: float           # per step left, on termination
    max_steps: int
    low: float               # rad/s, the rotors' speed range (0 without them)
    high: float


class Episode(NamedTuple):
    """What a task step writes for N vehicles, and its work rows."""

    steps: np.ndarray        # (N,) int64, counted here
    obs: np.ndarray          # (N, 9) float32, or (N, 10) with the rotors
    rewards: np.ndarray      # (N,)
    terminated: np.ndarray   # (N,) bool
    truncated: np.ndarray    # (N,) bool
    saved: np.ndarray        # (14, N) scratch: an idle vehicle's state


def _command_chunk(task, rotors, rows, first, last):
    """Write the plant's command rows of vehicles first..last: torque (N m) or rotor speeds."""
    action, active = task.action, task.active
    if rotors is None:
        limit = (task.max_torque[0], task.max_torque[1], task.max_torque[2])
        for k in range(first, last):
            i = numba.uint64(k)
            on = active[i]
            rows[0, i] = command(action[i, 0], on) * limit[0]
            rows[1, i] = command(action[i, 1], on) * limit[1]
            rows[2, i] = command(action[i, 2], on) * limit[2]
    else:
        low, high = task.low, task.high
        for k in range(first, last):
            i = numba.uint64(k)
            on = active[i]
            rows[0, i] = rotor_command(command(action[i, 0], on), low, high)
            rows[1, i] = rotor_command(command(action[i, 1], on), low, high)
            rows[2, i] = rotor_command(command(action[i, 2], on), low, high)
            rows[3, i] = rotor_command(command(action[i, 3], on), low, high)


def _keep_idle(state, actuator, rotors, task, saved, save, first, last):
    """Save (save True) or restore the state of the idle vehicles first..last in saved rows."""
    omega, q, active = state.omega, state.q, task.active
    for k in range(first, last):
        i = numba.uint64(k)
        if active[i]:
            continue
        if save:
            compiled.save_state(saved, omega, q, actuator, i)
            if rotors is not None:
                saved[10, i], saved[11, i], saved[12, i], saved[13, i] = row4(rotors.speeds, i)
        else:
            compiled.restore_state(saved, omega, q, actuator, i)
            if rotors is not None:
                speeds = rotors.speeds
                speeds[0, i], speeds[1, i] = saved[10, i], saved[11, i]
                speeds[2, i], speeds[3, i] = saved[12, i], saved[13, i]


def _observe_and_reward_chunk(state, task, episode, rotors, first, last):
    """Observe, reward and end the episodes of vehicles first..last."""
    omega, q, setpoint, action, active = state.omega, state.q, task.setpoint, task.action, \
        task.active
    limit, weights, penalty, max_steps = task.limit, task.weights, task.penalty, task.max_steps
    steps, obs, rewards, terminated, truncated = (episode.steps, episode.obs, episode.rewards,
                                                  episode.terminated, episode.truncated)
    for k in range(first, last):
        i = numba.uint64(k)
        ex, ey, ez = quaternion.error_vector(quaternion_of(q, i), quaternion_of(setpoint, i))
        wx, wy, wz = omega[0, i], omega[1, i], omega[2, i]
        ux = command(action[i, 0], active[i])
        uy = command(action[i, 1], active[i])
        uz = command(action[i, 2], active[i])
        uw = 0.0
        if rotors is not None:
            uw = command(action[i, 3], active[i])
        finite = math.isfinite(ex + ey + ez + wx + wy + wz + ux + uy + uz + uw)
        if not finite:
            # Nothing non-finite leaves: the observation of a diverged vehicle is zero.
            ex, ey, ez, wx, wy, wz, ux, uy, uz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            uw = 0.0
        obs[i, 0], obs[i, 1], obs[i, 2] = ex, ey, ez
        obs[i, 3], obs[i, 4], obs[i, 5] = wx, wy, wz
        obs[i, 6], obs[i, 7], obs[i, 8] = ux, uy, uz
        if rotors is not None:
            obs[i, 9] = uw
        if not active[i]:
            rewards[i] = 0.0
            terminated[i] = False
            truncated[i] = steps[i] >= max_steps
            continue
        steps[i] += 1
        out = not finite or (abs(wx) >= limit[0]) or (abs(wy) >= limit[1]) or (
            abs(wz) >= limit[2])
        cost = -reward((ex, ey, ez), (wx, wy, wz), (ux, uy, uz), weights)
        if rotors is not None:
            cost += weights[2] * (uw * uw)
        rewards[i] = -cost - penalty * (max_steps - steps[i]) if out else -cost
        terminated[i] = out
        truncated[i] = steps[i] >= max_steps


compiled.jitable(_command_chunk, _keep_idle, _observe_and_reward_chunk)


@compiled.jit
def step_rows(state, model, step, task, episode, tensor, lag, rotors):
    """
    Take one step of the task for N vehicles in place (see the module documentation).

    The plant's records (:func:`..sim.batch.plant_chunk`, stepped with no divergence
    hold): state (omega, q advanced; diverged unused), model (inertia, max_torque and
    limit (3, N) rows, h s), step (its command rows are written here from the action;
    the disturbance (3, N) N m, zeros for none); the task's rules (:class:`Task`) and
    what it writes (:class:`Episode`). The models, None when off: tensor (9, N), lag a
    :class:`..sim.batch.Lag`, rotors a :class:`..sim.batch.Rotors` (the action is then
    (N, 4) and obs (N, 10)).
    """
    n = state.omega.shape[1]
    actuator, _ = plant_batch.lag_rows(lag)
    active = task.active
    idle = 0
    for k in range(n):
        if not active[numba.uint64(k)]:
            idle += 1
    for first in range(0, n, compiled.CHUNK):
        last = min(first + compiled.CHUNK, n)
        if idle:
            _keep_idle(state, actuator, rotors, task, episode.saved, True, first, last)
        _command_chunk(task, rotors, step.command, first, last)
        plant_batch.plant_chunk(state, model, step, None, tensor, lag, rotors, first, last)
        if idle:
            _keep_idle(state, actuator, rotors, task, episode.saved, False, first, last)
        _observe_and_reward_chunk(state, task, episode, rotors, first, last)


@compiled.jit
def observe_rows(omega, orientation, setpoint, obs):
    """Write the task's observation (N, 9) of vehicles at rest on their actions (a reset)."""
    for k in range(omega.shape[1]):
        i = numba.uint64(k)
        ex, ey, ez = quaternion.error_vector(quaternion_of(orientation, i),
                                             quaternion_of(setpoint, i))
        obs[i, 0], obs[i, 1], obs[i, 2] = ex, ey, ez
        obs[i, 3], obs[i, 4], obs[i, 5] = omega[0, i], omega[1, i], omega[2, i]
        for c in range(6, obs.shape[1]):
            obs[i, c] = 0.0


def example(n, tensor=None, lagged=False, rotors=False):
    """Return step_rows' arguments for n vehicles at rest with these models (signatures)."""
    q = np.zeros((4, n))
    q[3] = 1.0
    width = 4 if rotors else 3
    one, zero = np.ones((3, n)), np.zeros((3, n))
    state = plant_batch.PlantState(np.zeros((3, n)), q, np.zeros(n, dtype=np.bool_))
    model = plant_batch.PlantModel(one, one.copy(), np.full((3, n), np.inf), 0.01)
    step = plant_batch.PlantStep(np.zeros((width, n)), zero, *(None,) * 6)
    rules = Task(q.copy(), np.zeros((n, width)), np.ones(n, dtype=np.bool_), np.ones(3),
                 np.full(3, np.inf), np.ones(3), 1.0, 10, 0.0, 1000.0)
    episode = Episode(np.zeros(n, dtype=np.int64),
                      np.zeros((n, ROTOR_OBSERVATION_SIZE if rotors else OBSERVATION_SIZE),
                               dtype=np.float32),
                      np.zeros(n), np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_),
                      np.zeros((14, n)))
    lag = plant_batch.Lag(np.zeros((3, n)), np.ones(n)) if lagged else None
    rotor_rows = None
    if rotors:
        rotor_rows = plant_batch.Rotors(np.zeros((4, n)), np.full(n, 0.02), np.full(n, 0.02),
                                        np.zeros(n), np.full(n, 1000.0), np.zeros((12, n)),
                                        np.zeros((4, n)), np.zeros((4, n)), None,
                                        np.zeros(n, dtype=np.bool_))
    return state, model, step, rules, episode, tensor, lag, rotor_rows


def signatures():
    """
    Return (kernel, arguments) of each signature of this module's kernels the package uses.

    The task step with principal axes or the full tensor, each with no actuator model,
    the torque lag or the rotors, and the reset's observation: 7 signatures.
    """
    tensor = np.zeros((9, 1))
    tensor[3:6] = 1.0
    examples = []
    for t in (None, tensor):
        for lagged in (False, True):
            examples.append((step_rows, example(1, t, lagged)))
        # The rotors (actuation motors), with principal axes or the tensor.
        examples.append((step_rows, example(1, t, rotors=True)))
    state, _, _, rules, episode = example(1)[:5]
    examples.append((observe_rows, (state.omega, state.q, rules.setpoint, episode.obs)))
    return examples


def compile_signatures(progress=False):
    """Compile (or load) each signature of this module's kernels that the package uses."""
    return compiled.prepare(signatures(), progress=progress)
