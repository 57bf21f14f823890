"""The compiled batch kernel: bit for bit N single-body runs, and loaded only where needed."""

import math
import os
import subprocess
import sys

import batch_steps
import body_steps
import numpy as np
import pytest
from quad_attitude_sim.physics import compiled, integrate, limits, quaternion, rigid_body

STUDY_J = (0.002, 0.002, 0.004)
H = 0.0125


def checked_rk4(omega, inertia, torque, h, steps=1, orientation=None, limit=None, record=None,
                tensor=None, actuator=None, time_constant=None, disturbance=None,
                actuator_record=None):
    """Call compiled.rk4 with the rows and models given one by one (its records built here)."""
    lag = None
    if actuator is not None or time_constant is not None or actuator_record is not None:
        lag = compiled.Lag(actuator, time_constant, actuator_record)
    return compiled.rk4(compiled.Body(omega, inertia, orientation, limit), torque, h, steps,
                        record, tensor, lag, disturbance)


def bodies(n, seed):
    """Return random omega (rad/s), per-body inertia (kg m^2), torque (N m), quaternions."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(-35.0, 35.0, (n, 3))
    # Per-body inertia, every one a rigid body (each J_i below the sum of the other two).
    inertia = rng.uniform(0.001, 0.004, (n, 3))
    inertia[:, 2] = np.minimum(inertia[:, 2], 0.99 * (inertia[:, 0] + inertia[:, 1]))
    torque = rng.uniform(-0.1, 0.1, (n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return omega, inertia, torque, q


def single_run(omega, inertia, torque, steps, limit, q=None):
    """Step one body on the plain-float path: omega (and q) after every step."""
    w, trail = tuple(omega), [tuple(omega)]
    for _ in range(steps):
        if q is None:
            w = rigid_body.rk4_step(w, tuple(inertia), tuple(torque), H)
        else:
            w, q = rigid_body.rk4_step_attitude(w, q, tuple(inertia), tuple(torque), H)
        w = limits.clamp(w, limit)
        trail.append(w)
    return np.array(trail), q


def test_zero_order_hold_with_clamp_and_per_body_inertia_across_chunks():
    # Three chunks, the last a short one; the clamp acts (rates start beyond 30 rad/s) and
    # every body has its own inertia and torque.
    n = 2 * compiled.CHUNK + 7
    omega, inertia, torque, _ = bodies(n, 1)
    limit = (30.0, 25.0, 30.0)
    _, trail = integrate.simulate(omega, inertia, torque, H, 9, max_angular_velocity=limit)
    _, last = integrate.simulate(omega, inertia, torque, H, 9, max_angular_velocity=limit,
                                 record=False)
    assert np.array_equal(last, trail[-1])
    clamped = 0
    for i in (0, 1, compiled.CHUNK - 1, compiled.CHUNK, 2 * compiled.CHUNK, n - 1,
              *range(3, n, 4099)):
        single, _ = single_run(omega[i], inertia[i], torque[i], 9, limit)
        assert np.array_equal(trail[:, i], single), i
        clamped += np.any(np.abs(single) == np.array(limit))
    assert clamped > 0


def test_no_clamp_is_the_unclamped_arithmetic_even_for_huge_rates():
    omega, inertia, torque, _ = bodies(64, 2)
    omega *= 1e3
    with np.errstate(all='ignore'):
        _, trail = integrate.simulate(omega, inertia, torque, H, 5)
        for i in range(64):
            single = [tuple(omega[i])]
            for _ in range(5):
                single.append(rigid_body.rk4_step(single[-1], tuple(inertia[i]),
                                                  tuple(torque[i]), H))
            assert np.array_equal(trail[:, i], np.array(single), equal_nan=True)
    assert np.any(np.isnan(trail[-1])) and np.any(np.abs(trail[1]) > 30.0)


def test_time_varying_torque_at_stage_times_equals_single_runs():
    n = 50
    omega, inertia, _, _ = bodies(n, 3)
    phase = np.linspace(0.0, math.pi, n)[:, None] * np.array([1.0, 2.0, 3.0])

    def torque(t):
        return 0.05 * np.sin(7.0 * t + phase)

    limit = (30.0, 30.0, 30.0)
    _, trail = integrate.simulate(omega, inertia, torque, 0.01, 40, max_angular_velocity=limit,
                                  t0=0.3)
    for i in range(0, n, 7):
        _, single = integrate.simulate(omega[i], inertia[i], lambda t, i=i: torque(t)[i], 0.01,
                                       40, max_angular_velocity=limit, t0=0.3)
        assert np.array_equal(trail[:, i], single)
    # The one-step form: torque_of_t returning (N, 3).
    step = batch_steps.rk4_step_timed(omega, inertia, torque, 0.3, 0.01)
    for i in (0, n - 1):
        assert tuple(step[i]) == body_steps.rk4_step_timed(
            tuple(omega[i]), tuple(inertia[i]), lambda t, i=i: torque(t)[i], 0.3, 0.01)


def test_batch_attitude_step_equals_the_single_body_attitude_step():
    n = 3000
    omega, inertia, torque, q = bodies(n, 4)
    new_omega, new_q = batch_steps.rk4_step_attitude(omega, q, inertia, torque, H)
    assert new_omega.shape == (n, 3) and new_q.shape == (n, 4)
    for i in range(0, n, 37):
        w, qi = rigid_body.rk4_step_attitude(tuple(omega[i]), tuple(q[i]), tuple(inertia[i]),
                                             tuple(torque[i]), H)
        assert tuple(new_omega[i]) == w and tuple(new_q[i]) == qi
    # Shared (3,) inertia and torque broadcast; one quaternion for all.
    shared_omega, shared_q = batch_steps.rk4_step_attitude(omega, q[0], STUDY_J, torque[0], H)
    w, qi = rigid_body.rk4_step_attitude(tuple(omega[5]), tuple(q[0]), STUDY_J,
                                         tuple(torque[0]), H)
    assert tuple(shared_omega[5]) == w and tuple(shared_q[5]) == qi


def test_kernel_attitude_over_many_steps_with_clamp_equals_the_simulator_arithmetic():
    from quad_attitude_sim.physics import compiled
    n = 700
    omega, inertia, torque, q = bodies(n, 5)
    limit = (30.0, 30.0, 30.0)
    rows = [np.ascontiguousarray(a.T) for a in (omega, q, inertia, torque)]
    w, qr, j, tau = rows
    record = np.empty((13, n, 3))
    record[0] = omega
    compiled.rk4_rows((w, j, qr, np.array(limit)), (tau, tau, tau), H, 12, record)
    for i in range(0, n, 23):
        single, qi = single_run(omega[i], inertia[i], torque[i], 12, limit, tuple(q[i]))
        assert np.array_equal(record[:, i], single)
        assert tuple(qr[:, i]) == qi


def test_renormalisation_is_math_hypot_bit_for_bit_at_every_scale():
    from quad_attitude_sim.physics import compiled
    rng = np.random.default_rng(6)
    q = rng.normal(size=(20000, 4)) * np.exp(rng.uniform(-4, 4, (20000, 1)))
    q[:500] *= 1e-310           # all subnormal
    q[500:1000] *= 1e300        # near overflow
    q[1000:1500, :3] *= 1e-170  # some components' squares underflow
    q[1500:1510] = [0.0, 0.0, 0.0, 0.0]
    q[1510:1520, 2] = np.nan
    q[1520:1530, 0] = -np.inf
    rows = np.ascontiguousarray(q.T)
    compiled.normalize_rows(rows)
    for i in range(len(q)):
        expected = quaternion.normalize_quaternion(tuple(q[i]))
        got = tuple(rows[:, i])
        assert got == expected or (all(map(math.isnan, got))
                                   and all(map(math.isnan, expected))), (i, q[i])


def test_a_diverging_body_stays_visible_and_leaves_the_others_alone():
    omega = np.array([[1e200, 1e200, 0.0], [1.0, -2.0, 0.5]])
    inertia = (0.002, 0.003, 0.004)
    _, last = integrate.simulate(omega, inertia, (0.0, 0.0, 0.0), H, 3, record=False)
    assert not np.all(np.isfinite(last[0]))
    _, single = integrate.simulate(omega[1], inertia, (0.0, 0.0, 0.0), H, 3)
    assert np.array_equal(last[1], single[-1])


def _modules_after(code):
    out = subprocess.run([sys.executable, '-c', code + '\nimport sys\nprint(sorted(m for m in '
                          'sys.modules if m.split(".")[0] in ("numba", "llvmlite", '
                          '"gymnasium")))'], capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_importing_dynamics_and_stepping_one_body_never_loads_numba():
    assert _modules_after(
        'from quad_attitude_sim.physics import integrate, rigid_body\n'
        'from quad_attitude_sim.sim import params, simulator\n'
        'rigid_body.rk4_step((1.0, 2.0, 3.0), (0.002, 0.002, 0.004), (0.0, 0.0, 0.0), 0.01)\n'
        'integrate.simulate((1.0, 2.0, 3.0), (0.002, 0.002, 0.004), (0.1, 0.0, 0.0), 0.01, 5)\n'
        'simulator.Simulator(params.defaults()).step()') == '[]'
    # A batch call is what loads it (so the check above can fail).
    assert "'numba'" in _modules_after(
        'import numpy as np\nfrom quad_attitude_sim.physics import integrate\n'
        'integrate.simulate(np.zeros((2, 3)), (0.002, 0.002, 0.004), (0.0, 0.0, 0.0), 0.01, 1)')


def test_a_second_process_loads_the_kernels_from_the_cache():
    code = ('from quad_attitude_sim.physics import compiled\ncompiled.compile_signatures()\n'
            's = compiled.rk4_rows.stats\n'
            'print(sum(s.cache_hits.values()), sum(s.cache_misses.values()),'
            ' compiled.cache_dir())')
    run = [sys.executable, '-c', code]
    subprocess.run(run, check=True, capture_output=True)   # compiles if needed
    hits, misses, directory = subprocess.run(run, check=True, capture_output=True,
                                             text=True).stdout.split()
    assert (int(hits), int(misses)) == (1, 0)
    assert any(name.startswith('compiled.rk4_rows') and name.endswith('.nbi')
               for name in os.listdir(directory))


@pytest.mark.parametrize('shape', [(2, 5, 3), (1, 3)])
def test_batch_step_keeps_any_leading_shape(shape):
    rng = np.random.default_rng(8)
    omega = rng.uniform(-5, 5, shape)
    step = batch_steps.rk4_step(omega, STUDY_J, (0.01, 0.0, -0.01), H)
    assert step.shape == shape
    flat = omega.reshape(-1, 3)
    assert tuple(step.reshape(-1, 3)[-1]) == rigid_body.rk4_step(tuple(flat[-1]), STUDY_J,
                                                                 (0.01, 0.0, -0.01), H)


def test_checked_entry_point_runs_the_kernel_and_refuses_a_wrong_layout():
    omega, inertia, torque, q = bodies(10, 9)
    w, j, t, qr = (np.ascontiguousarray(a.T) for a in (omega, inertia, torque, q))
    record = np.empty((4, 10, 3))
    record[0] = omega
    checked_rk4(w, j, t, H, steps=3, orientation=qr, limit=(30.0, 30.0, 30.0), record=record)
    single, qi = single_run(omega[4], inertia[4], torque[4], 3, (30.0, 30.0, 30.0), tuple(q[4]))
    assert np.array_equal(record[:, 4], single) and tuple(qr[:, 4]) == qi
    with pytest.raises(ValueError, match=r'inertia must have shape \(3, 10\)'):
        checked_rk4(w, j[:, :9].copy(), t, H)
    with pytest.raises(ValueError, match='torque_start must be C-contiguous'):
        checked_rk4(w, j, np.asfortranarray(np.ones((3, 10))), H)
    with pytest.raises(ValueError, match='orientation must have shape'):
        checked_rk4(w, j, t, H, orientation=np.zeros((3, 10)))
    with pytest.raises(ValueError, match='record must be'):
        checked_rk4(w, j, t, H, steps=2, record=np.empty((2, 10, 3)))
    with pytest.raises(ValueError, match='omega must be a 2-D'):
        checked_rk4(omega[0], j, t, H)


# The fidelity models in the kernel: full inertia tensor and actuator lag -----------------

def tensor_bodies(n, seed):
    """Return bodies() plus products of inertia (kg m^2), lag T (s) and disturbances (N m)."""
    omega, inertia, torque, q = bodies(n, seed)
    rng = np.random.default_rng(seed + 100)
    # |J_xy| + |J_xz| < J_xx and so on: diagonally dominant, so positive definite.
    products = rng.uniform(-0.3, 0.3, (n, 3)) * inertia.min(axis=1, keepdims=True)
    lag = rng.uniform(0.01, 0.05, n)
    actuator = rng.uniform(-0.1, 0.1, (n, 3))
    disturbance = rng.uniform(-0.05, 0.05, (n, 3))
    return omega, inertia, torque, q, products, lag, actuator, disturbance


def model_of(inertia, products):
    if products is None:
        return rigid_body.PrincipalInertia.of(inertia)
    return rigid_body.InertiaTensor.of(inertia, products)


def single_model_run(omega, q, model, torque, steps, limit, lag=None):
    """
    Step one body with rk4_step_model, or rk4_step_lagged when lag = (T, tau_a0, d).

    Returns omega after every step (steps + 1, 3), the quaternion, and tau_a's trail.
    """
    w, trail, applied = tuple(omega), [tuple(omega)], []
    if lag is not None:
        u = tuple(lag[1])
        applied.append(u)
    for _ in range(steps):
        if lag is None:
            w, q = body_steps.rk4_step_model(w, q, model, tuple(torque), H)
        else:
            w, q, u = body_steps.rk4_step_lagged(w, q, u, model, tuple(torque), tuple(lag[2]),
                                                 float(lag[0]), H)
            applied.append(u)
        w = limits.clamp(w, limit)
        trail.append(w)
    return np.array(trail), q, np.array(applied)


def model_rows(n, seed, tensor, lag):
    """Return the bodies, their kernel rows and the compiled.rk4 keyword arguments."""
    from quad_attitude_sim.physics import compiled
    omega, inertia, torque, q, products, time_constant, actuator, disturbance = tensor_bodies(
        n, seed)
    rows = {name: np.ascontiguousarray(a.T) for name, a in (
        ('omega', omega), ('inertia', inertia), ('torque', torque), ('orientation', q),
        ('actuator', actuator), ('disturbance', disturbance))}
    models = {}
    if tensor:
        models['tensor'] = compiled.tensor_rows(rows['inertia'], products.T)
    if lag:
        models.update(actuator=rows['actuator'], time_constant=time_constant,
                      disturbance=rows['disturbance'])
    bodies_ = (omega, inertia, torque, q, products if tensor else None, time_constant,
               actuator, disturbance)
    return bodies_, rows, models


@pytest.mark.parametrize('tensor, lag', [(True, False), (False, True), (True, True)],
                         ids=['tensor', 'lag', 'tensor+lag'])
def test_models_across_chunks_with_clamp_and_per_body_models_equal_single_runs(tensor, lag):
    # Three chunks, the last a short one; every body its own inertia, products, lag T,
    # initial tau_a, torque and disturbance; the clamp acts; the attitude rides along.
    from quad_attitude_sim.physics import compiled
    n = 2 * compiled.CHUNK + 7
    steps = 9
    limit = (30.0, 25.0, 30.0)
    (omega, inertia, torque, q, products, time_constant, actuator,
     disturbance), rows, models = model_rows(n, 21, tensor, lag)
    record = np.empty((steps + 1, n, 3))
    record[0] = omega
    applied = np.empty((steps + 1, n, 3)) if lag else None
    if lag:
        applied[0] = actuator
        models['actuator_record'] = applied
    checked_rk4(rows['omega'], rows['inertia'], rows['torque'], H, steps=steps,
                orientation=rows['orientation'], limit=limit, record=record, **models)
    clamped = 0
    for i in (0, 1, compiled.CHUNK - 1, compiled.CHUNK, 2 * compiled.CHUNK, n - 1,
              *range(3, n, 4099)):
        model = model_of(inertia[i], None if products is None else products[i])
        trail, qi, tau_a = single_model_run(
            omega[i], tuple(q[i]), model, torque[i], steps, limit,
            (time_constant[i], actuator[i], disturbance[i]) if lag else None)
        assert np.array_equal(record[:, i], trail), i
        assert tuple(rows['orientation'][:, i]) == qi, i
        if lag:
            assert np.array_equal(applied[:, i], tau_a), i
            assert tuple(rows['actuator'][:, i]) == tuple(tau_a[-1])
        clamped += np.any(np.abs(trail) == np.array(limit))
    assert clamped > 0


def test_models_over_many_steps_and_through_simulate_equal_single_runs():
    # 150 steps of tensor + lag with the quaternion (the checked entry point), and the same
    # bodies through integrate.simulate (no attitude there), against single bodies.
    n, steps, limit = 300, 150, (30.0, 30.0, 30.0)
    (omega, inertia, torque, q, products, time_constant, actuator,
     disturbance), rows, models = model_rows(n, 22, True, True)
    checked_rk4(rows['omega'], rows['inertia'], rows['torque'], H, steps=steps,
                orientation=rows['orientation'], limit=limit, **models)
    t, trail, applied = integrate.simulate(
        omega, inertia, torque, H, steps, max_angular_velocity=limit, inertia_products=products,
        actuator_time_constant=time_constant, actuator_torque0=actuator, disturbance=disturbance)
    assert t.shape == (steps + 1,) and trail.shape == applied.shape == (steps + 1, n, 3)
    for i in range(0, n, 29):
        model = rigid_body.InertiaTensor.of(inertia[i], products[i])
        single, qi, tau_a = single_model_run(omega[i], tuple(q[i]), model, torque[i], steps,
                                             limit, (time_constant[i], actuator[i],
                                                     disturbance[i]))
        assert tuple(rows['omega'][:, i]) == tuple(single[-1])
        assert tuple(rows['orientation'][:, i]) == qi
        assert tuple(rows['actuator'][:, i]) == tuple(tau_a[-1])
        assert np.array_equal(trail[:, i], single) and np.array_equal(applied[:, i], tau_a)
    # One body through simulate takes the same path.
    _, one, one_applied = integrate.simulate(
        omega[5], inertia[5], torque[5], H, steps, max_angular_velocity=limit,
        inertia_products=products[5], actuator_time_constant=float(time_constant[5]),
        actuator_torque0=actuator[5], disturbance=disturbance[5])
    assert np.array_equal(one, trail[:, 5]) and np.array_equal(one_applied, applied[:, 5])


@pytest.mark.parametrize('tensor, lag', [(True, False), (False, True), (True, True)],
                         ids=['tensor', 'lag', 'tensor+lag'])
def test_models_without_clamp_follow_the_unclamped_arithmetic_even_for_huge_rates(tensor, lag):
    n, steps = 64, 5
    (omega, inertia, torque, q, products, time_constant, actuator,
     disturbance), rows, models = model_rows(n, 23, tensor, lag)
    rows['omega'] *= 1e3
    omega = omega * 1e3
    record = np.empty((steps + 1, n, 3))
    record[0] = omega
    with np.errstate(all='ignore'):
        checked_rk4(rows['omega'], rows['inertia'], rows['torque'], H, steps=steps,
                    orientation=rows['orientation'], record=record, **models)
        for i in range(n):
            model = model_of(inertia[i], None if products is None else products[i])
            trail, qi, _ = single_model_run(
                omega[i], tuple(q[i]), model, torque[i], steps, None,
                (time_constant[i], actuator[i], disturbance[i]) if lag else None)
            assert np.array_equal(record[:, i], trail, equal_nan=True), i
            assert np.array_equal(rows['orientation'][:, i], qi, equal_nan=True), i
    assert np.any(np.isnan(record[-1])) and np.any(np.abs(record[1]) > 30.0)


def test_model_kernel_equals_simulators_with_those_models_on():
    # N Simulators with a shared tensor and lag and each its own inertia, commands beyond
    # max_torque and disturbances; the kernel on rows with the saturated commands.
    from quad_attitude_sim.physics import compiled
    from quad_attitude_sim.sim import params
    from quad_attitude_sim.sim.simulator import Simulator
    n, steps = 12, 80
    rng = np.random.default_rng(24)
    products, lag, max_torque = [0.0002, -0.0001, 0.00005], 0.03, (0.1, 0.08, 0.1)
    # Not the study's planar body (J_x + J_y = J_z): every product may be non-zero.
    inertia = np.array([0.0022, 0.0025, 0.0035]) * rng.uniform(0.9, 1.1, (n, 1))
    omega0 = rng.uniform(-28.0, 28.0, (n, 3))
    q0 = rng.normal(size=(n, 4))
    sims = [Simulator(params.validate({
        'inertia': list(inertia[i]), 'inertia_products': products,
        'actuator_time_constant': lag, 'max_torque': list(max_torque),
        'initial_angular_velocity': list(omega0[i]), 'initial_orientation': list(q0[i])}))
        for i in range(n)]
    omega = np.ascontiguousarray(omega0.T)
    q = np.array([s.orientation for s in sims]).T.copy()
    j = np.ascontiguousarray(inertia.T)
    tensor = compiled.tensor_rows(j, np.array(products))
    actuator = np.zeros((3, n))
    clamped = 0
    for _ in range(steps):
        command = rng.uniform(-0.15, 0.15, (n, 3))
        disturbance = rng.uniform(-0.02, 0.02, (n, 3))
        saturated = np.ascontiguousarray(np.clip(command, -np.array(max_torque),
                                                 max_torque).T)
        checked_rk4(omega, j, saturated, H, orientation=q, limit=(30.0, 30.0, 30.0),
                    tensor=tensor, actuator=actuator, time_constant=lag,
                    disturbance=np.ascontiguousarray(disturbance.T))
        for i, sim in enumerate(sims):
            sim.command_torque(command[i])
            sim.apply_disturbance(disturbance[i])
            result = sim.step()
            assert result.angular_velocity == tuple(omega[:, i])
            assert result.orientation == tuple(q[:, i])
            assert result.applied_torque == tuple(actuator[:, i])
            clamped += result.clamped
    assert clamped > 0


def stage_time_reference(omega, model, torque_of_t, t0, steps, lag=None):
    """
    Plain-float RK4 with the command at the stage times, in rk4_step_lagged's order.

    Without the lag: rk4_step_model's stages with tau(t), tau(t + h/2) at stages 2 and 3,
    tau(t + h). With lag = (T, tau_a0): the lag's stages take those as tau_sat.
    """
    w = tuple(omega)
    u = None if lag is None else tuple(lag[1])
    half, sixth = 0.5 * H, H / 6.0
    for k in range(steps):
        t = t0 + k * H
        commands = [tuple(torque_of_t(t)), tuple(torque_of_t(t + half)), None,
                    tuple(torque_of_t(t + H))]
        commands[2] = commands[1]
        a, g, ws, us = [], [], [w], [u]
        for stage, c in enumerate((0.0, half, half, H)):
            if stage:
                ws.append(tuple(x + c * d for x, d in zip(w, a[-1])))
                if lag is not None:
                    us.append(tuple(x + c * d for x, d in zip(u, g[-1])))
            s = commands[stage]
            if lag is None:
                tau = s
            else:
                g.append(tuple((si - ui) / lag[0] for si, ui in zip(s, us[-1])))
                tau = tuple(ui + 0.0 for ui in us[-1])
            a.append(rigid_body.angular_acceleration_model(ws[-1], model, tau))
        w = tuple(x + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                  for x, a1, a2, a3, a4 in zip(w, *a))
        if lag is not None:
            u = tuple(x + sixth * (g1 + 2.0 * g2 + 2.0 * g3 + g4)
                      for x, g1, g2, g3, g4 in zip(u, *g))
    return w, u


@pytest.mark.parametrize('lagged', [False, True], ids=['tensor', 'tensor+lag'])
def test_models_with_torque_at_the_stage_times_equal_the_documented_stage_order(lagged):
    n, steps = 40, 30
    omega, inertia, _, _, products, time_constant, actuator, _ = tensor_bodies(n, 25)
    phase = np.linspace(0.0, math.pi, n)[:, None] * np.array([1.0, 2.0, 3.0])

    def torque(t):
        return 0.05 * np.sin(7.0 * t + phase)

    kwargs = {'inertia_products': products}
    if lagged:
        kwargs.update(actuator_time_constant=time_constant, actuator_torque0=actuator)
    final = integrate.simulate(omega, inertia, torque, H, steps, t0=0.3, record=False, **kwargs)
    for i in range(0, n, 7):
        model = rigid_body.InertiaTensor.of(inertia[i], products[i])
        w, u = stage_time_reference(omega[i], model, lambda t, i=i: torque(t)[i], 0.3, steps,
                                    (time_constant[i], actuator[i]) if lagged else None)
        assert tuple(final[1][i]) == w
        if lagged:
            assert tuple(final[2][i]) == u
    # A callable that holds its value gives the zero-order hold's bits.
    held = integrate.simulate(omega, inertia, lambda t: 0.01 * np.ones((n, 3)), H, 5,
                              record=False, **kwargs)
    zoh = integrate.simulate(omega, inertia, 0.01 * np.ones((n, 3)), H, 5, record=False,
                             **kwargs)
    assert all(np.array_equal(a, b) for a, b in zip(held, zoh))


def test_batch_model_steps_equal_single_steps_with_shared_and_per_body_models():
    n = 200
    omega, inertia, torque, q, products, time_constant, actuator, disturbance = tensor_bodies(
        n, 26)
    per_body = rigid_body.InertiaTensor.batch(inertia, products)
    for i in (0, 77, n - 1):
        single = rigid_body.InertiaTensor.of(inertia[i], products[i])
        assert tuple(float(f[i]) for f in per_body) == single
    shared = rigid_body.InertiaTensor.of(inertia[0], products[0])
    principal = rigid_body.PrincipalInertia.batch(inertia)

    def own(i):
        return rigid_body.InertiaTensor.of(inertia[i], products[i])

    for model, single in ((per_body, own), (shared, lambda i: shared),
                          (principal, lambda i: rigid_body.PrincipalInertia.of(inertia[i]))):
        w, qq = batch_steps.rk4_step_model(omega, q, model, torque, H)
        w2, q2, u2 = batch_steps.rk4_step_lagged(omega, q, actuator, model, torque, disturbance,
                                                 time_constant, H)
        for i in range(0, n, 19):
            assert (tuple(w[i]), tuple(qq[i])) == body_steps.rk4_step_model(
                tuple(omega[i]), tuple(q[i]), single(i), tuple(torque[i]), H)
            assert (tuple(w2[i]), tuple(q2[i]), tuple(u2[i])) == body_steps.rk4_step_lagged(
                tuple(omega[i]), tuple(q[i]), tuple(actuator[i]), single(i), tuple(torque[i]),
                tuple(disturbance[i]), float(time_constant[i]), H)
    with pytest.raises(ValueError, match='finite and > 0 s'):
        batch_steps.rk4_step_lagged(omega, q, actuator, shared, torque, disturbance,
                                    np.where(np.arange(n) == 3, 0.0, 0.02), H)
    # A PrincipalInertia batch without the lag is the ideal plant's attitude step.
    assert all(np.array_equal(a, b) for a, b in zip(
        batch_steps.rk4_step_model(omega, q, principal, torque, H),
        batch_steps.rk4_step_attitude(omega, q, inertia, torque, H)))


def test_tensor_rows_are_the_single_body_factor_and_refuse_a_bad_tensor():
    from quad_attitude_sim.physics import compiled
    _, inertia, _, _, products, *_ = tensor_bodies(50, 27)
    rows = compiled.tensor_rows(inertia.T, products.T)
    assert rows.shape == (9, 50) and rows.flags.c_contiguous
    for i in range(50):
        assert tuple(rows[:, i]) == rigid_body.InertiaTensor.of(inertia[i], products[i])[3:]
    bad = products.copy()
    bad[17] = [0.01, 0.0, 0.0]   # |J_xy| beyond J_xx: not positive definite
    with pytest.raises(ValueError, match='body 17 not positive definite: pivot d_y'):
        compiled.tensor_rows(inertia.T, bad.T)


def test_checked_entry_point_refuses_wrong_model_rows():
    omega, inertia, torque, q = bodies(10, 28)
    w, j, t = (np.ascontiguousarray(a.T) for a in (omega, inertia, torque))
    u = np.zeros((3, 10))
    with pytest.raises(ValueError, match=r'tensor must have shape \(9, 10\)'):
        checked_rk4(w, j, t, H, tensor=np.zeros((12, 10)))
    with pytest.raises(ValueError, match='needs time_constant'):
        checked_rk4(w, j, t, H, actuator=u)
    with pytest.raises(ValueError, match='need actuator'):
        checked_rk4(w, j, t, H, time_constant=0.02)
    with pytest.raises(ValueError, match=r'finite and > 0 s for every body'):
        checked_rk4(w, j, t, H, actuator=u, time_constant=np.array([0.02] * 9 + [0.0]))
    with pytest.raises(ValueError, match=r'shape \(10,\)'):
        checked_rk4(w, j, t, H, actuator=u, time_constant=np.full(9, 0.02))
    with pytest.raises(ValueError, match=r'disturbance must have shape \(3, 10\)'):
        checked_rk4(w, j, t, H, actuator=u, time_constant=0.02, disturbance=np.zeros((3, 9)))
    with pytest.raises(ValueError, match='actuator_record must be'):
        checked_rk4(w, j, t, H, steps=2, actuator=u, time_constant=0.02,
                    actuator_record=np.empty((2, 10, 3)))
    before = w.copy()
    with pytest.raises(ValueError):
        checked_rk4(w, j, t, H, actuator=u, time_constant=-1.0)
    assert np.array_equal(w, before)   # refused before anything moved
