"""
The reference implementations that the benchmarks measure the project against.

Each is written here once and nowhere else, in the obvious or the historical way,
with the same IEEE operations in the same order as the project where the bench
compares bits:

* :func:`numpy_steps` (:func:`study_rk4_step`, :func:`study_rhs`): one body, RK4
  the way the reference study writes it, a new numpy array per derivative.
* :func:`plain_float_steps`: one body, hand-unrolled on local floats, the floor
  for Python.
* :func:`numpy_naive_simulate` (:func:`naive_rhs`): N bodies over (N, 3) arrays,
  a fresh array per operation.
* :func:`numpy_inplace_simulate`: N bodies, one numpy call per IEEE operation on
  preallocated buffers (the package's batch path before the compiled kernel).
* :class:`NumpyAttitudeVectorEnv`: the vector env's task in plain numpy.
"""

import numpy as np
from quad_attitude_sim.physics import quaternion


def study_rhs(w, J, tau):
    """Euler's equations as the reference study writes them: a new numpy array each call."""
    return np.array([(tau[0] + (J[1] - J[2]) * w[1] * w[2]) / J[0],
                     (tau[1] + (J[2] - J[0]) * w[2] * w[0]) / J[1],
                     (tau[2] + (J[0] - J[1]) * w[0] * w[1]) / J[2]])


def study_rk4_step(w, J, tau, h):
    """Take one RK4 step the study's way: numpy arithmetic on 3-vectors."""
    k1 = study_rhs(w, J, tau)
    k2 = study_rhs(w + h / 2 * k1, J, tau)
    k3 = study_rhs(w + h / 2 * k2, J, tau)
    k4 = study_rhs(w + h * k3, J, tau)
    return w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def numpy_steps(n, omega, inertia, torque, h):
    """Take n steps of :func:`study_rk4_step`; return the final omega."""
    w, inertia, torque = np.array(omega), np.array(inertia), np.array(torque)
    for _ in range(n):
        w = study_rk4_step(w, inertia, torque, h)
    return tuple(w.tolist())


def plain_float_steps(n, omega, inertia, torque, h):
    """Take n steps hand-unrolled on local floats: the floor for Python."""
    wx, wy, wz = omega
    jx, jy, jz = inertia
    tx, ty, tz = torque
    cx, cy, cz = jy - jz, jz - jx, jx - jy
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(n):
        a1x = (tx + cx * wy * wz) / jx
        a1y = (ty + cy * wz * wx) / jy
        a1z = (tz + cz * wx * wy) / jz
        bx, by, bz = wx + half * a1x, wy + half * a1y, wz + half * a1z
        a2x = (tx + cx * by * bz) / jx
        a2y = (ty + cy * bz * bx) / jy
        a2z = (tz + cz * bx * by) / jz
        bx, by, bz = wx + half * a2x, wy + half * a2y, wz + half * a2z
        a3x = (tx + cx * by * bz) / jx
        a3y = (ty + cy * bz * bx) / jy
        a3z = (tz + cz * bx * by) / jz
        bx, by, bz = wx + h * a3x, wy + h * a3y, wz + h * a3z
        a4x = (tx + cx * by * bz) / jx
        a4y = (ty + cy * bz * bx) / jy
        a4z = (tz + cz * bx * by) / jz
        wx = wx + sixth * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
        wy = wy + sixth * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
        wz = wz + sixth * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)
    return (wx, wy, wz)


def naive_rhs(w, J, tau):
    """Euler's equations over (N, 3) arrays, a fresh array per operation."""
    return np.stack([(tau[:, 0] + (J[1] - J[2]) * w[:, 1] * w[:, 2]) / J[0],
                     (tau[:, 1] + (J[2] - J[0]) * w[:, 2] * w[:, 0]) / J[1],
                     (tau[:, 2] + (J[0] - J[1]) * w[:, 0] * w[:, 1]) / J[2]], axis=1)


def numpy_naive_simulate(omega0, inertia, torque, h, steps):
    """Integrate (N, 3) bodies with a straightforward numpy RK4; return the final omega."""
    w, J = np.array(omega0), np.asarray(inertia)
    for _ in range(steps):
        k1 = naive_rhs(w, J, torque)
        k2 = naive_rhs(w + h / 2 * k1, J, torque)
        k3 = naive_rhs(w + h / 2 * k2, J, torque)
        k4 = naive_rhs(w + h * k3, J, torque)
        w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return w


def numpy_inplace_simulate(omega0, inertia, torque, h, steps, chunk=16384):
    """
    Integrate (N, 3) bodies, zero-order hold: the numpy in-place loop of the old batch path.

    One numpy call per IEEE operation of RK4 on preallocated (3, chunk) buffers,
    omega kept in 5 rows (x y z x y) so the cyclic products are one call each;
    the same operations in the same order as the kernel, so the same bits.
    inertia and torque are (3,) or (N, 3). Returns the final omega, (N, 3).
    """
    omega0 = np.asarray(omega0, dtype=float)
    n = omega0.shape[0]

    def rows(value):
        array = np.asarray(value, dtype=float)
        if array.ndim == 1:
            return array.reshape(3, 1).copy()
        return np.array(np.broadcast_to(array, (n, 3)).T, order='C')

    omega = np.empty((5, n))
    omega[0:3] = omega0.T
    omega[3:5] = omega[0:2]
    j = rows(inertia)
    c = np.stack([j[1] - j[2], j[2] - j[0], j[0] - j[1]])
    tau = rows(torque)
    m = max(1, min(n, chunk))
    stage = np.empty((5, m))
    product, rate, total = np.empty((3, m)), np.empty((3, m)), np.empty((3, m))

    def part(array, s):
        return array if array.shape[1] == 1 else array[:, s]

    chunks = []
    for first in range(0, n, m):
        s = slice(first, first + m)
        size = min(m, n - first)
        chunks.append((omega[:, s], part(j, s), part(c, s), part(tau, s), stage[:, :size],
                       product[:, :size], rate[:, :size], total[:, :size]))
    mul, add, div, copy = np.multiply, np.add, np.divide, np.copyto
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(steps):
        for w, js, cs, t, e, p, r, acc in chunks:
            w0, w1, w2 = w[0:3], w[1:4], w[2:5]
            e0, e1, e2 = e[0:3], e[1:4], e[2:5]
            mul(cs, w1, out=p)
            mul(p, w2, out=p)
            add(t, p, out=acc)
            div(acc, js, out=acc)
            previous = acc
            for coefficient, doubled in ((half, True), (half, True), (h, False)):
                mul(coefficient, previous, out=p)
                add(w0, p, out=e0)
                copy(e[3:5], e[0:2])
                mul(cs, e1, out=p)
                mul(p, e2, out=p)
                add(t, p, out=r)
                div(r, js, out=r)
                if doubled:
                    mul(2.0, r, out=p)
                    add(acc, p, out=acc)
                else:
                    add(acc, r, out=acc)
                previous = r
            mul(sixth, acc, out=acc)
            add(w0, acc, out=w0)
            copy(w[3:5], w[0:2])
    return np.ascontiguousarray(omega[0:3].T)


class NumpyAttitudeVectorEnv:
    """
    The vector env's task written the obvious way in numpy: the bench's baseline.

    State (N, 3) omega and (N, 4) quaternions; one numpy expression per RK4
    stage (omega and quaternion) and per observation or reward term, a fresh
    array each; NEXT_STEP auto-reset with numpy draws. Same task as
    :class:`quad_attitude_sim.envs.AttitudeVectorEnv`.
    """

    def __init__(self, num_envs, config, seed=0):
        self.n = num_envs
        self.c = config
        self.rng = np.random.default_rng(seed)
        self.J = np.tile(np.array(config.sim.inertia), (num_envs, 1))
        self.max_torque = np.array(config.sim.max_torque)
        self.limit = np.array(config.sim.max_angular_velocity)
        self.h = config.sim.step_size
        self.omega = np.zeros((num_envs, 3))
        self.q = np.tile([0.0, 0.0, 0.0, 1.0], (num_envs, 1))
        self.ref = self.q.copy()
        self.steps = np.zeros(num_envs, dtype=int)
        self.autoreset = np.zeros(num_envs, dtype=bool)
        self._draw(np.arange(num_envs))

    def _rotations(self, k, angle):
        axis = self.rng.normal(size=(k, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        half = 0.5 * self.rng.uniform(0.0, angle, (k, 1))
        return np.concatenate([np.sin(half) * axis, np.cos(half)], axis=1)

    def _draw(self, index):
        k = len(index)
        self.ref[index] = self._rotations(k, self.c.setpoint_angle)
        self.q[index] = quaternion.multiply_arrays(self.ref[index],
                                                   self._rotations(k, self.c.initial_angle))
        self.omega[index] = self.rng.uniform(-self.c.initial_rate, self.c.initial_rate, (k, 3))
        self.steps[index] = 0

    def _rhs(self, w, tau):
        J = self.J
        return np.stack([(tau[:, 0] + (J[:, 1] - J[:, 2]) * w[:, 1] * w[:, 2]) / J[:, 0],
                         (tau[:, 1] + (J[:, 2] - J[:, 0]) * w[:, 2] * w[:, 0]) / J[:, 1],
                         (tau[:, 2] + (J[:, 0] - J[:, 1]) * w[:, 0] * w[:, 1]) / J[:, 2]],
                        axis=1)

    def _qdot(self, q, w):
        pure = np.concatenate([w, np.zeros((len(w), 1))], axis=1)
        return 0.5 * quaternion.multiply_arrays(q, pure)

    def step(self, actions):
        """Take one step of every vehicle; return obs, reward, terminated, truncated, {}."""
        ended = self.autoreset
        if ended.any():
            self._draw(np.flatnonzero(ended))
        u = np.where(ended[:, None], 0.0, np.clip(actions, -1.0, 1.0))
        tau = u * self.max_torque
        h, w, q = self.h, self.omega, self.q
        k1 = self._rhs(w, tau)
        b1 = self._qdot(q, w)
        w2 = w + h / 2 * k1
        k2 = self._rhs(w2, tau)
        b2 = self._qdot(q + h / 2 * b1, w2)
        w3 = w + h / 2 * k2
        k3 = self._rhs(w3, tau)
        b3 = self._qdot(q + h / 2 * b2, w3)
        w4 = w + h * k3
        k4 = self._rhs(w4, tau)
        b4 = self._qdot(q + h * b3, w4)
        new_w = np.clip(w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), -self.limit, self.limit)
        new_q = q + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        new_q = new_q / np.linalg.norm(new_q, axis=1, keepdims=True)
        self.omega = np.where(ended[:, None], w, new_w)
        self.q = np.where(ended[:, None], q, new_q)
        conj = self.ref * np.array([-1.0, -1.0, -1.0, 1.0])
        err = quaternion.multiply_arrays(conj, self.q)
        e = 2.0 * np.where(err[:, 3:] < 0.0, -1.0, 1.0) * err[:, :3]
        obs = np.concatenate([e, self.omega, u], axis=1).astype(np.float32)
        self.steps = np.where(ended, 0, self.steps + 1)
        out = np.any(np.abs(self.omega) >= self.limit, axis=1) | ~np.all(
            np.isfinite(self.omega), axis=1)
        cost = (self.c.attitude_weight * np.sum(e * e, axis=1)
                + self.c.rate_weight * np.sum(self.omega * self.omega, axis=1)
                + self.c.effort_weight * np.sum(u * u, axis=1))
        penalty = self.c.termination_penalty * (self.c.max_steps - self.steps)
        reward = np.where(ended, 0.0, -cost - np.where(out, penalty, 0.0))
        terminated = out & ~ended
        truncated = self.steps >= self.c.max_steps
        self.autoreset = terminated | truncated
        return obs, reward, terminated, truncated, {}
