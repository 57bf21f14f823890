"""
Benchmarks of the compiled batch kernel and the Gymnasium environments (issue 11).

Called by :mod:`.bench` (``make bench``); every figure has a baseline measured in
the same run, repeats interleaved:

* ``kernel_ns_per_body_step``: :func:`rigid_body.simulate` on N bodies (the kernel)
  against the naive numpy RK4 of :mod:`.bench` and against the numpy in-place
  loop that was the package's batch path before the kernel (kept here, as
  :func:`numpy_inplace_simulate`, as a baseline only); all give the same bits.
* ``kernel_compile_s``: the first call's compile time in a fresh process with an
  empty cache, then the cached load in the next process, and numba's import.
* ``single_body_us``: the compiled kernel called for one body against the
  plain-float :func:`rigid_body.rk4_step` (and the attitude step against
  :func:`rigid_body.rk4_step_attitude`), in this process.
* ``node_startup_s``: the installed attitude_sim from process start to its first
  angular_velocity at a probe, against the same node in a process that first
  imports numba and loads the cached kernel (the cost of making the compiled
  kernel the single-body path).
* ``vector_env``: one ``step()`` of the native vector env at 4096 vehicles
  against one bare kernel call for the same N, and against a plain numpy
  vector env of the same task written the obvious way (one numpy expression per
  RK4 stage and per observation or reward term); the single ``AttitudeEnv``
  through ``gymnasium.make`` (wrappers included) against
  :func:`rigid_body.rk4_step_attitude`.
* ``kernel_models_ns_per_body_step``: the kernel with the fidelity models on (full
  inertia tensor, actuator lag, both; with and without the attitude) against the
  ideal plant in the same run, and ``kernel_compile_s``'s ``models_*`` figures: the
  compile and cached load of the models' signatures.
* ``vector_env_models``: one ``step()`` of the vector env with each fidelity model on
  (and all of them) against the env with none, and the single ``AttitudeEnv`` with all
  of them against none. No targets: the figures of the models' cost.
"""

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from quad_attitude_sim.physics import rigid_body

ENV_ID = 'quad_attitude_sim/Attitude-v0'

CONFIG = {
    'full': {'sizes': (1_000, 100_000, 1_000_000), 'body_steps': 8_000_000, 'repeats': 3,
             'single_steps': 20_000, 'startup_repeats': 5, 'env_n': 4096, 'env_steps': 200,
             'env_repeats': 5, 'single_env_steps': 20_000, 'single_repeats': 5},
    'smoke': {'sizes': (10, 300), 'body_steps': 3_000, 'repeats': 2, 'single_steps': 300,
              'compile_models': 'one',
              'startup_repeats': 1, 'env_n': 64, 'env_steps': 5, 'env_repeats': 2,
              'single_env_steps': 200, 'single_repeats': 2},
}

# Issue 11's targets: (ratio, relation, limit, what it says).
TARGETS = (
    ('kernel N=100000 numpy_naive / project', '>=', 7.0, '>= 7 x faster than naive numpy'),
    ('kernel N=1000000 numpy_naive / project', '>=', 7.0, '>= 7 x faster than naive numpy'),
    ('kernel N=100000 numpy_inplace / project', '>=', 2.0, '>= 2 x the old in-place loop'),
    ('kernel N=1000000 numpy_inplace / project', '>=', 2.0, '>= 2 x the old in-place loop'),
    ('kernel N=1000 numpy_inplace / project', '>=', 1.0, 'no slower than the old loop'),
    ('vector_env step / bare kernel', '<=', 3.0, 'step() <= 3 x one bare kernel call'),
    ('vector_env steps/s / numpy vector env', '>=', 5.0, '>= 5 x a plain numpy vector env'),
    ('AttitudeEnv make step / rk4_step_attitude', '<=', 6.0,
     'env.step() <= 6 x rk4_step_attitude'),
)
# The two conditions for one compiled RK4 serving single bodies too.
SWITCH_STARTUP_LIMIT_S = 0.5


def _stats(values):
    from .bench import stats
    return stats(values)


def _interleaved(variants, repeats):
    from .bench import _interleaved
    return _interleaved(variants, repeats)


# The batch loop of the package before the kernel, as a baseline -----------------------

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


def bench_kernel(sizes, body_steps, repeats, inplace=True):
    """
    Return ns per body-step of the kernel, naive numpy and the old in-place loop, per N.

    inplace=False leaves the old loop out (``make bench``'s batch rows of issue 5).
    """
    from .bench import numpy_naive_simulate, STUDY_J, H
    rng = np.random.default_rng(11)
    rows = []
    for n in sizes:
        steps = max(2, round(body_steps / n))
        omega0 = rng.uniform(-5.0, 5.0, (n, 3))
        torque = rng.uniform(-1e-3, 1e-3, (n, 3))
        variants = {
            'project': lambda: rigid_body.simulate(omega0, STUDY_J, torque, H, steps,
                                                   record=False)[1],
            'numpy_naive': lambda: numpy_naive_simulate(omega0, STUDY_J, torque, H, steps),
        }
        if inplace:
            variants['numpy_inplace'] = lambda: numpy_inplace_simulate(omega0, STUDY_J, torque,
                                                                       H, steps)
        seconds, finals = _interleaved(variants, repeats)
        row = {'N': n, 'steps': steps}
        for name in variants:
            row[name] = _stats([s / (n * steps) * 1e9 for s in seconds[name]])
        row['same_bits'] = all(np.array_equal(finals['project'], finals[name])
                               for name in variants)
        rows.append(row)
    return rows


def bench_kernel_models(sizes, body_steps, repeats):
    """
    Return ns per body-step of the kernel with the fidelity models against the ideal plant.

    Omega only through :func:`rigid_body.simulate` (as ``kernel_ns_per_body_step``), and
    with the attitude through :func:`compiled.rk4` on rows; interleaved repeats per N.
    """
    from quad_attitude_sim.physics import compiled
    from .bench import STUDY_J, H
    rng = np.random.default_rng(12)
    products = (1e-4, 0.0, 0.0)
    rows = []
    for n in sizes:
        steps = max(2, round(body_steps / n))
        omega0 = rng.uniform(-5.0, 5.0, (n, 3))
        torque = rng.uniform(-1e-3, 1e-3, (n, 3))
        w = np.ascontiguousarray(omega0.T)
        q = np.zeros((4, n))
        q[3] = 1.0
        j = np.array(np.broadcast_to(np.array(STUDY_J)[:, None], (3, n)))
        t = np.ascontiguousarray(torque.T)
        tensor = compiled.tensor_rows(j, np.array(products))
        u = np.zeros((3, n))

        def simulate(**models):
            return lambda: rigid_body.simulate(omega0, STUDY_J, torque, H, steps, record=False,
                                               **models)[1]

        variants = {
            'ideal': simulate(),
            'tensor': simulate(inertia_products=products),
            'lag': simulate(actuator_time_constant=0.02),
            'tensor_lag': simulate(inertia_products=products, actuator_time_constant=0.02),
            'ideal_attitude': lambda: compiled.rk4(w, j, t, H, steps, orientation=q),
            'tensor_lag_attitude': lambda: compiled.rk4(w, j, t, H, steps, orientation=q,
                                                        tensor=tensor, actuator=u,
                                                        time_constant=0.02),
        }
        seconds, _ = _interleaved(variants, repeats)
        row = {'N': n, 'steps': steps}
        for name in variants:
            row[name] = _stats([s / (n * steps) * 1e9 for s in seconds[name]])
        rows.append(row)
    return rows


COMPILE_PROGRAM = """
import json, sys, time
import numpy as np
start = time.perf_counter()
import numba
imported = time.perf_counter()
from quad_attitude_sim.physics import compiled
loaded = time.perf_counter()
compiled.compile_all(task=False)
physics = time.perf_counter()
compiled.compile_all()
done = time.perf_counter()
if sys.argv[1] == 'all':
    compiled.compile_all(models=True)
else:
    # The smoke run: one of the models' signatures (all of them take over a minute).
    one = np.ones((3, 1))
    compiled.rk4(one.copy(), one, one, 0.01, tensor=compiled.tensor_rows(one, np.zeros(3)))
models = time.perf_counter()
s = compiled.rk4_rows.stats
print(json.dumps({'numba_import_s': imported - start, 'module_import_s': loaded - imported,
                  'physics_s': physics - loaded, 'kernels_s': done - loaded,
                  'models_s': models - done,
                  'cache_hits': sum(s.cache_hits.values()),
                  'cache_misses': sum(s.cache_misses.values())}))
"""


def bench_compile(models='all'):
    """
    Return the kernels' compile time (empty cache) and cached load time, fresh processes.

    models: 'all' also compiles every signature of the fidelity models
    (``compile_all(models=True)``), 'one' a single one (the smoke run).
    """
    with tempfile.TemporaryDirectory(prefix='quad_attitude_sim_numba_') as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = []
        for _ in range(2):
            out = subprocess.run([sys.executable, '-c', COMPILE_PROGRAM, models], env=env,
                                 capture_output=True, text=True, check=True).stdout
            runs.append(json.loads(out.strip().splitlines()[-1]))
    first, cached = runs
    return {'first_call_compile_s': first['kernels_s'], 'cached_load_s': cached['kernels_s'],
            'cached_load_physics_s': cached['physics_s'],
            'models_compile_s': first['models_s'], 'models_cached_load_s': cached['models_s'],
            'numba_import_s': cached['numba_import_s'], 'first_run': first,
            'cached_run': cached}


# Single body: compiled call against the plain-float path ----------------------------

def bench_single_body(steps, repeats):
    """Return us per single-body step: compiled kernel calls against the plain-float path."""
    from quad_attitude_sim.physics import compiled
    from .bench import OMEGA0, STUDY_J, TORQUE, H
    compiled.compile_all()
    inf = np.full(3, np.inf)
    nothing = np.empty((0, 1, 3))
    no_q = np.empty((4, 0))
    q0 = (0.0, 0.0, 0.0, 1.0)

    def plain():
        w = OMEGA0
        for _ in range(steps):
            w = rigid_body.rk4_step(w, STUDY_J, TORQUE, H)
        return w

    def plain_attitude():
        w, q = OMEGA0, q0
        for _ in range(steps):
            w, q = rigid_body.rk4_step_attitude(w, q, STUDY_J, TORQUE, H)
        return w + q

    def compiled_rows(attitude):
        def run():
            w = np.array(OMEGA0).reshape(3, 1)
            q = np.array(q0).reshape(4, 1) if attitude else no_q
            j = np.array(STUDY_J).reshape(3, 1)
            t = np.array(TORQUE).reshape(3, 1)
            step = compiled.rk4_rows
            for _ in range(steps):
                step(w, q, j, t, t, t, H, 1, inf, nothing)
            return tuple(w[:, 0]) + (tuple(q[:, 0]) if attitude else ())
        return run

    def compiled_tuples():
        # What a drop-in rk4_step(omega, inertia, torque, h) would pay: its three 3-tuples
        # made into kernel rows, the call, a tuple back.
        w = OMEGA0
        step = compiled.rk4_rows
        for _ in range(steps):
            rows = np.array(w).reshape(3, 1)
            t = np.array(TORQUE).reshape(3, 1)
            step(rows, no_q, np.array(STUDY_J).reshape(3, 1), t, t, t, H, 1, inf, nothing)
            w = tuple(rows[:, 0].tolist())
        return w

    def compiled_simulator_style():
        # What Simulator.step would pay with its state kept as kernel rows: the held torque
        # written into its row, one call, omega and the quaternion read out as the tuples
        # of a StepResult.
        w = np.array(OMEGA0).reshape(3, 1)
        q = np.array(q0).reshape(4, 1)
        j = np.array(STUDY_J).reshape(3, 1)
        t = np.empty((3, 1))
        step = compiled.rk4_rows
        for _ in range(steps):
            t[:, 0] = TORQUE
            step(w, q, j, t, t, t, H, 1, inf, nothing)
            out = tuple(w[:, 0].tolist()) + tuple(q[:, 0].tolist())
        return out

    variants = {'plain_float_rk4_step': plain, 'compiled_rows': compiled_rows(False),
                'compiled_tuple_in_out': compiled_tuples,
                'plain_float_rk4_step_attitude': plain_attitude,
                'compiled_rows_attitude': compiled_rows(True),
                'compiled_attitude_simulator_style': compiled_simulator_style}
    seconds, finals = _interleaved(variants, repeats)
    result = {name: _stats([s / steps * 1e6 for s in seconds[name]]) for name in variants}
    result['steps'] = steps
    result['same_bits'] = (finals['plain_float_rk4_step'] == finals['compiled_rows']
                           == finals['compiled_tuple_in_out']
                           and finals['plain_float_rk4_step_attitude']
                           == finals['compiled_rows_attitude']
                           == finals['compiled_attitude_simulator_style'])
    return result


# Node start-up with and without the compiled kernel ------------------------------------

KERNEL_NODE_PROGRAM = """
import sys
from quad_attitude_sim.physics import compiled
compiled.compile_all(task=False)
from quad_attitude_sim.ros.attitude_sim import main
sys.exit(main())
"""


def bench_node_startup(domain, repeats):
    """
    Return seconds from process start to the first angular_velocity at a probe.

    'installed': the installed attitude_sim executable; 'kernel_loaded': the
    same node in a process that first imports numba and loads the cached kernel
    (warm cache: it is loaded once before timing). Interleaved repeats.
    """
    from geometry_msgs.msg import Vector3Stamped
    from quad_attitude_sim.ros.testing import installed_config, NodeProcess
    from .bench import _namespace, probe_node, program as command, QOS
    params_file = installed_config()
    subprocess.run([sys.executable, '-c', 'from quad_attitude_sim.physics import compiled; '
                    'compiled.compile_all()'], check=True)
    seconds = {'installed': [], 'kernel_loaded': []}
    cpu = {'installed': [], 'kernel_loaded': []}
    for k in range(repeats):
        for name in seconds:
            namespace = _namespace(f'startup_{name}_{k}')
            arrived = []
            with probe_node(domain, namespace) as probe:
                probe.node.create_subscription(Vector3Stamped, 'angular_velocity',
                                               lambda _: arrived.append(time.monotonic()),
                                               QOS, raw=True)
                run = None if name == 'installed' else command(KERNEL_NODE_PROGRAM)
                start = time.monotonic()
                with NodeProcess('--params-file', params_file, command=run, namespace=namespace,
                                 domain=domain) as node:
                    probe.spin_until(lambda: arrived, 60.0, 'angular_velocity', node)
                    # CPU seconds of the node so far: its start-up work, which other load on
                    # the machine stretches in wall time but does not add to.
                    cpu[name].append(node.cpu_seconds())
                seconds[name].append(arrived[0] - start)
    result = {name: _stats(values) for name, values in seconds.items()}
    result['cpu_s'] = {name: _stats(values) for name, values in cpu.items()}
    result['samples'] = seconds
    result['growth_s'] = result['kernel_loaded']['median'] - result['installed']['median']
    result['cpu_growth_s'] = (result['cpu_s']['kernel_loaded']['median']
                              - result['cpu_s']['installed']['median'])
    return result


# Environments ----------------------------------------------------------------------------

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

    @staticmethod
    def _mul(p, q):
        return np.stack([p[:, 3] * q[:, 0] + q[:, 3] * p[:, 0] + p[:, 1] * q[:, 2]
                         - p[:, 2] * q[:, 1],
                         p[:, 3] * q[:, 1] + q[:, 3] * p[:, 1] + p[:, 2] * q[:, 0]
                         - p[:, 0] * q[:, 2],
                         p[:, 3] * q[:, 2] + q[:, 3] * p[:, 2] + p[:, 0] * q[:, 1]
                         - p[:, 1] * q[:, 0],
                         p[:, 3] * q[:, 3] - np.sum(p[:, :3] * q[:, :3], axis=1)], axis=1)

    def _rotations(self, k, angle):
        axis = self.rng.normal(size=(k, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        half = 0.5 * self.rng.uniform(0.0, angle, (k, 1))
        return np.concatenate([np.sin(half) * axis, np.cos(half)], axis=1)

    def _draw(self, index):
        k = len(index)
        self.ref[index] = self._rotations(k, self.c.setpoint_angle)
        self.q[index] = self._mul(self.ref[index], self._rotations(k, self.c.initial_angle))
        self.omega[index] = self.rng.uniform(-self.c.initial_rate, self.c.initial_rate, (k, 3))
        self.steps[index] = 0

    def _rhs(self, w, tau):
        J = self.J
        return np.stack([(tau[:, 0] + (J[:, 1] - J[:, 2]) * w[:, 1] * w[:, 2]) / J[:, 0],
                         (tau[:, 1] + (J[:, 2] - J[:, 0]) * w[:, 2] * w[:, 0]) / J[:, 1],
                         (tau[:, 2] + (J[:, 0] - J[:, 1]) * w[:, 0] * w[:, 1]) / J[:, 2]],
                        axis=1)

    def _qdot(self, q, w):
        return 0.5 * self._mul(q, np.concatenate([w, np.zeros((len(w), 1))], axis=1))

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
        err = self._mul(conj, self.q)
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


def bench_envs(n, steps, repeats, single_steps):
    """Return the vector env, the bare kernel, the numpy env and the single env's figures."""
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    from quad_attitude_sim.physics import compiled
    from .bench import OMEGA0, STUDY_J, TORQUE, H
    venv = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode='vector_entry_point')
    venv.reset(seed=0)
    numpy_env = NumpyAttitudeVectorEnv(n, venv.unwrapped.config)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.0, 1.0, (steps, n, 3)).astype(np.float32)
    fleet = venv.unwrapped._fleet
    omega, q = fleet.omega.copy(), fleet.orientation.copy()
    inertia, torque = fleet.inertia.copy(), np.full((3, n), 1e-3)
    inf, nothing = np.full(3, np.inf), np.empty((0, n, 3))

    def run_vector():
        for a in actions:
            venv.step(a)

    def run_bare():
        for _ in range(steps):
            compiled.rk4_rows(omega, q, inertia, torque, torque, torque, H, 1, inf, nothing)

    def run_numpy():
        for a in actions:
            numpy_env.step(a)

    seconds, _ = _interleaved({'vector_env': run_vector, 'bare_kernel': run_bare,
                               'numpy_vector_env': run_numpy}, repeats)
    per_step = {name: _stats([s / steps * 1e6 for s in values])
                for name, values in seconds.items()}

    env = gymnasium.make(ENV_ID)
    env.reset(seed=0)
    single_actions = [np.float32(v) for v in rng.uniform(-1, 1, (64, 3))]

    def run_single_env():
        for k in range(single_steps):
            _, _, terminated, truncated, _ = env.step(single_actions[k & 63])
            if terminated or truncated:
                env.reset()

    def run_attitude_step():
        w, qq = OMEGA0, (0.0, 0.0, 0.0, 1.0)
        for _ in range(single_steps):
            w, qq = rigid_body.rk4_step_attitude(w, qq, STUDY_J, TORQUE, H)

    seconds, _ = _interleaved({'attitude_env_make_step': run_single_env,
                               'rk4_step_attitude': run_attitude_step}, repeats)
    single = {name: _stats([s / single_steps * 1e6 for s in values])
              for name, values in seconds.items()}
    venv.close()
    env.close()
    return {'num_envs': n, 'steps': steps, 'step_us': per_step,
            'env_steps_per_s': {name: n / (per_step[name]['median'] * 1e-6)
                                for name in ('vector_env', 'numpy_vector_env')},
            'single_us': single}


ENV_MODELS = {
    'lag': {'actuator_time_constant': 0.02},
    'tensor': {'inertia_products': [1e-4, 0.0, 0.0]},
    'gyro': {'gyro_noise_density': 0.003, 'gyro_bias_random_walk': 0.0005},
    'turbulence': {'turbulence': {'sigma': [0.01] * 3, 'correlation_time': [0.2] * 3}},
}
ENV_MODELS['all'] = {k: v for options in list(ENV_MODELS.values()) for k, v in options.items()}


def bench_env_models(n, steps, repeats, single_steps):
    """Return us per step() of the envs with each fidelity model on, against none."""
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401  (registers the environment)
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.0, 1.0, (steps, n, 3)).astype(np.float32)
    made = {'off': {}, **ENV_MODELS}
    venvs = {}
    for name, options in made.items():
        venvs[name] = gymnasium.make_vec(ENV_ID, num_envs=n,
                                         vectorization_mode='vector_entry_point', **options)
        venvs[name].reset(seed=0)

    def stepping(venv):
        def run():
            for a in actions:
                venv.step(a)
        return run

    seconds, _ = _interleaved({name: stepping(v) for name, v in venvs.items()}, repeats)
    vector = {name: _stats([s / steps * 1e6 for s in values]) for name, values in seconds.items()}
    singles = {name: gymnasium.make(ENV_ID, **made[name]) for name in ('off', 'all')}
    single_actions = [np.float32(v) for v in rng.uniform(-1, 1, (64, 3))]

    def single(env):
        env.reset(seed=0)

        def run():
            for k in range(single_steps):
                _, _, terminated, truncated, _ = env.step(single_actions[k & 63])
                if terminated or truncated:
                    env.reset()
        return run

    seconds, _ = _interleaved({name: single(env) for name, env in singles.items()}, repeats)
    single_us = {name: _stats([s / single_steps * 1e6 for s in values])
                 for name, values in seconds.items()}
    for env in list(venvs.values()) + list(singles.values()):
        env.close()
    return {'num_envs': n, 'steps': steps, 'step_us': vector, 'single_us': single_us}


# Hooks for bench.py -----------------------------------------------------------------

NAMES = ('kernel', 'envs', 'startup')


def run(config, domain, wanted):
    """Run the benchmarks of this module named in wanted; return their raw results."""
    raw = {}
    if 'kernel' in wanted:
        raw['kernel'] = bench_kernel(config['sizes'], config['body_steps'], config['repeats'])
        raw['kernel_models'] = bench_kernel_models(config['sizes'], config['body_steps'],
                                                   config['repeats'])
        raw['kernel_compile'] = bench_compile(config.get('compile_models', 'all'))
        raw['single_body'] = bench_single_body(config['single_steps'], config['single_repeats'])
    if 'envs' in wanted:
        raw['envs'] = bench_envs(config['env_n'], config['env_steps'], config['env_repeats'],
                                 config['single_env_steps'])
        raw['env_models'] = bench_env_models(config['env_n'], config['env_steps'],
                                             config['env_repeats'], config['single_env_steps'])
    if 'startup' in wanted:
        raw['node_startup'] = bench_node_startup(domain, config['startup_repeats'])
    return raw


def add_figures(raw, out, ratios):
    """Add this module's keys to the report (out) and its ratios (speed-ups, costs)."""
    if 'kernel' in raw:
        out['kernel_ns_per_body_step'] = [
            {'N': row['N'], **{k: row[k]['median']
                               for k in ('project', 'numpy_naive', 'numpy_inplace')}}
            for row in raw['kernel']]
        for row in raw['kernel']:
            for base in ('numpy_naive', 'numpy_inplace'):
                ratios[f'kernel N={row["N"]} {base} / project'] = (
                    row[base]['median'] / row['project']['median'])
        out['kernel_models_ns_per_body_step'] = [
            {'N': row['N'], **{k: v['median'] for k, v in row.items() if isinstance(v, dict)}}
            for row in raw['kernel_models']]
        for row in raw['kernel_models']:
            for name in ('tensor', 'lag', 'tensor_lag'):
                ratios[f'kernel models N={row["N"]} {name} / ideal'] = (
                    row[name]['median'] / row['ideal']['median'])
            ratios[f'kernel models N={row["N"]} tensor_lag_attitude / ideal_attitude'] = (
                row['tensor_lag_attitude']['median'] / row['ideal_attitude']['median'])
        c = raw['kernel_compile']
        out['kernel_compile_s'] = {k: c[k] for k in ('first_call_compile_s', 'cached_load_s',
                                                     'cached_load_physics_s',
                                                     'models_compile_s', 'models_cached_load_s',
                                                     'numba_import_s')}
        s = raw['single_body']
        out['single_body_us'] = {k: v['median'] for k, v in s.items() if isinstance(v, dict)}
        ratios['single body compiled_rows / plain_float'] = (
            s['compiled_rows']['median'] / s['plain_float_rk4_step']['median'])
        ratios['single body compiled_tuple_in_out / plain_float'] = (
            s['compiled_tuple_in_out']['median'] / s['plain_float_rk4_step']['median'])
        ratios['single body attitude compiled_rows / plain_float'] = (
            s['compiled_rows_attitude']['median']
            / s['plain_float_rk4_step_attitude']['median'])
        ratios['single body attitude compiled_simulator_style / plain_float'] = (
            s['compiled_attitude_simulator_style']['median']
            / s['plain_float_rk4_step_attitude']['median'])
    if 'envs' in raw:
        e = raw['envs']
        out['vector_env'] = {'num_envs': e['num_envs'],
                             'step_us': {k: v['median'] for k, v in e['step_us'].items()},
                             'env_steps_per_s': e['env_steps_per_s'],
                             'single_us': {k: v['median'] for k, v in e['single_us'].items()}}
        ratios['vector_env step / bare kernel'] = (e['step_us']['vector_env']['median']
                                                   / e['step_us']['bare_kernel']['median'])
        ratios['vector_env steps/s / numpy vector env'] = (
            e['env_steps_per_s']['vector_env'] / e['env_steps_per_s']['numpy_vector_env'])
        ratios['AttitudeEnv make step / rk4_step_attitude'] = (
            e['single_us']['attitude_env_make_step']['median']
            / e['single_us']['rk4_step_attitude']['median'])
    if 'env_models' in raw:
        m = raw['env_models']
        out['vector_env_models'] = {
            'num_envs': m['num_envs'],
            'step_us': {k: v['median'] for k, v in m['step_us'].items()},
            'single_us': {k: v['median'] for k, v in m['single_us'].items()}}
        for name, value in m['step_us'].items():
            if name != 'off':
                ratios[f'vector_env models {name} / off'] = (value['median']
                                                             / m['step_us']['off']['median'])
        ratios['AttitudeEnv models all / off'] = (m['single_us']['all']['median']
                                                  / m['single_us']['off']['median'])
    if 'node_startup' in raw:
        n = raw['node_startup']
        out['node_startup_s'] = {'installed': n['installed']['median'],
                                 'kernel_loaded': n['kernel_loaded']['median'],
                                 'growth_s': n['growth_s'],
                                 'cpu_installed': n['cpu_s']['installed']['median'],
                                 'cpu_kernel_loaded': n['cpu_s']['kernel_loaded']['median'],
                                 'cpu_growth_s': n['cpu_growth_s']}
    if 'single_body' in raw and 'node_startup' in raw:
        # The node's step is the attitude step; the fair compiled form keeps its state as
        # kernel rows and reads the StepResult's tuples out (a drop-in tuple API is slower).
        faster = ratios['single body attitude compiled_simulator_style / plain_float'] < 1.0
        small = raw['node_startup']['growth_s'] < SWITCH_STARTUP_LIMIT_S
        out['single_body_switch'] = {
            'compiled_call_faster': bool(faster),
            'startup_growth_below_0_5_s': bool(small),
            'switch': bool(faster and small)}


def table(raw, ratios):
    """Return the printed lines of this module's figures."""
    from .bench import _row
    lines = []
    for row in raw.get('kernel', []):
        n = row['N']
        lines.append(_row(f'kernel N={n} project', row['project'], 'ns/body-step',
                          f'{ratios[f"kernel N={n} numpy_naive / project"]:.1f} x faster than '
                          f'naive, {ratios[f"kernel N={n} numpy_inplace / project"]:.2f} x '
                          f'the in-place loop, {row["steps"]} steps'))
        lines.append(_row(f'kernel N={n} numpy_naive', row['numpy_naive'], 'ns/body-step'))
        lines.append(_row(f'kernel N={n} numpy_inplace (old loop)', row['numpy_inplace'],
                          'ns/body-step', f'same bits: {row["same_bits"]}'))
    for row in raw.get('kernel_models', []):
        n = row['N']
        for name in ('tensor', 'lag', 'tensor_lag', 'ideal_attitude', 'tensor_lag_attitude'):
            base = 'ideal_attitude' if name == 'tensor_lag_attitude' else 'ideal'
            note = (f'{row[name]["median"] / row[base]["median"]:.2f} x the ideal plant '
                    f'({row[base]["median"]:.2f})')
            if name == 'ideal_attitude':
                note = 'the ideal plant with the attitude, through compiled.rk4'
            elif name != 'tensor_lag_attitude':
                note += ', through simulate'
                if 'tensor' in name:
                    note += ' (the tensor factorised in the call)'
            lines.append(_row(f'kernel models N={n} {name}', row[name], 'ns/body-step', note))
    if 'kernel_compile' in raw:
        c = raw['kernel_compile']
        lines.append(f'{"kernel compile (first call, empty cache)":<44} '
                     f'{c["first_call_compile_s"]:>12.3f} s; cached load '
                     f'{c["cached_load_s"]:.3f} s (RK4 alone {c["cached_load_physics_s"]:.3f}); '
                     f'numba import {c["numba_import_s"]:.3f} s')
        lines.append(f'{"kernel compile, fidelity models":<44} '
                     f'{c["models_compile_s"]:>12.3f} s; cached load '
                     f'{c["models_cached_load_s"]:.3f} s')
    if 'single_body' in raw:
        s = raw['single_body']
        for name in ('plain_float_rk4_step', 'compiled_rows', 'compiled_tuple_in_out',
                     'plain_float_rk4_step_attitude', 'compiled_rows_attitude',
                     'compiled_attitude_simulator_style'):
            lines.append(_row(f'single body {name}', s[name], 'us/step'))
        lines.append(f'{"  single body same bits":<44} {s["same_bits"]}')
    if 'envs' in raw:
        e = raw['envs']
        n = e['num_envs']
        for name in ('vector_env', 'bare_kernel', 'numpy_vector_env'):
            note = (f'{e["env_steps_per_s"][name]:,.0f} env-steps/s'
                    if name in e['env_steps_per_s'] else '')
            lines.append(_row(f'{name} step, {n} envs', e['step_us'][name], 'us/step', note))
        for name in ('attitude_env_make_step', 'rk4_step_attitude'):
            lines.append(_row(f'single {name}', e['single_us'][name], 'us/step'))
    if 'env_models' in raw:
        m = raw['env_models']
        off = m['step_us']['off']['median']
        for name, value in m['step_us'].items():
            note = f'{m["num_envs"] / (value["median"] * 1e-6):,.0f} env-steps/s'
            if name != 'off':
                note += f', {value["median"] / off:.2f} x off'
            lines.append(_row(f'vector_env models {name}, {m["num_envs"]} envs', value,
                              'us/step', note))
        for name, value in m['single_us'].items():
            lines.append(_row(f'single AttitudeEnv models {name}', value, 'us/step'))
    if 'node_startup' in raw:
        n = raw['node_startup']
        for name in ('installed', 'kernel_loaded'):
            lines.append(_row(f'node start-up to first message, {name}', n[name], 's',
                              f'CPU {n["cpu_s"][name]["median"]:.3f} s'))
        lines.append(f'{"  start-up growth with the kernel loaded":<44} {n["growth_s"]:>12.3f} s'
                     f' (CPU {n["cpu_growth_s"]:.3f} s)')
    return lines


def switch_verdict(figures):
    """Return the printed verdict on one compiled RK4 for single bodies, or ''."""
    v = figures.get('single_body_switch')
    if not v:
        return ''
    return ('single-body switch (issue 11): compiled call faster: '
            f'{v["compiled_call_faster"]}; start-up growth < {SWITCH_STARTUP_LIMIT_S} s: '
            f'{v["startup_growth_below_0_5_s"]} -> '
            + ('both hold' if v['switch'] else 'keep the plain-float single-body path'))
