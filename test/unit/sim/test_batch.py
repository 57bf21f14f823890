"""The batch plant of N vehicles: each vehicle bit for bit a Simulator with its parameters."""

import numpy as np
import pytest

from quad_attitude_sim.sim import params
from quad_attitude_sim.sim.batch import BatchPlant
from quad_attitude_sim.sim.simulator import Simulator

MODELS = {
    'ideal': {},
    'tensor': {'inertia_products': [0.0002, 0.0001, -0.0001]},
    'lag': {'actuator_time_constant': 0.02},
    'tensor+lag': {'inertia_products': [0.0002, 0.0001, -0.0001],
                   'actuator_time_constant': 0.03},
}


def vehicles(n, seed, **shared):
    """Return n validated parameter sets: each its own inertia, limits and initial state."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        # Not the study's planar body, so that every product of inertia may be non-zero.
        inertia = np.array([0.0022, 0.0025, 0.0035]) * rng.uniform(0.9, 1.1)
        out.append(params.validate({
            'inertia': list(inertia), 'max_torque': list(rng.uniform(0.05, 0.1, 3)),
            'max_angular_velocity': list(rng.uniform(20.0, 30.0, 3)),
            'initial_angular_velocity': list(rng.uniform(-25.0, 25.0, 3)),
            'initial_orientation': list(rng.normal(size=4)), **shared}))
    return out


def same(a, b):
    """Return True for the same numbers to the bit (NaN where the other has NaN)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    nan = np.isnan(a)
    return (a.shape == b.shape and np.array_equal(nan, np.isnan(b))
            and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)))


def assert_same(batch_step, results, plant):
    for i, r in enumerate(results):
        assert tuple(batch_step.angular_velocity[:, i]) == r.angular_velocity, i
        assert tuple(batch_step.orientation[:, i]) == r.orientation, i
        assert tuple(batch_step.applied_torque[:, i]) == r.applied_torque, i
        assert tuple(batch_step.disturbance_torque[:, i]) == r.disturbance_torque, i
        assert same(batch_step.angular_acceleration[:, i], r.angular_acceleration), i
        assert same(batch_step.kinetic_energy[i], r.kinetic_energy), i
        assert (batch_step.saturated[i], batch_step.clamped[i], batch_step.diverged[i]) == (
            r.saturated, r.clamped, r.diverged), i
        assert tuple(plant.omega[:, i]) == r.angular_velocity


@pytest.mark.parametrize('model', list(MODELS))
def test_each_vehicle_of_the_batch_is_a_simulator_bit_for_bit(model):
    n, steps = 16, 120
    sets = vehicles(n, 1, **MODELS[model])
    plant = BatchPlant(sets)
    sims = [Simulator(p) for p in sets]
    rng = np.random.default_rng(2)
    saturated = clamped = 0
    for k in range(steps):
        command = rng.uniform(-0.15, 0.15, (3, n))
        disturbance = rng.uniform(-0.02, 0.02, (3, n)) if k % 3 else np.zeros((3, n))
        results = []
        for i, sim in enumerate(sims):
            sim.command_torque(command[:, i])
            sim.apply_disturbance(disturbance[:, i])
            results.append(sim.step())
        out = plant.step(command, disturbance)
        assert_same(out, results, plant)
        saturated += out.saturated.sum()
        clamped += out.clamped.sum()
    assert saturated > 0 and clamped > 0
    # A reset of some vehicles is theirs alone, as Simulator.reset.
    plant.reset([3, 7])
    for i in (3, 7):
        sims[i].reset()
    command = rng.uniform(-0.15, 0.15, (3, n))
    results = []
    for i, sim in enumerate(sims):
        sim.command_torque(command[:, i])
        sim.apply_disturbance((0.0, 0.0, 0.0))
        results.append(sim.step())
    assert_same(plant.step(command), results, plant)


@pytest.mark.parametrize('model', ['ideal', 'tensor+lag'])
def test_a_diverging_vehicle_is_held_and_leaves_the_others_alone(model):
    sets = vehicles(4, 3, **MODELS[model])
    # Vehicle 2 spins at 1e200 rad/s with no effective clamp: its next step overflows.
    sets[2] = sets[2].with_changes(initial_angular_velocity=[1e200, 1e200, 0.0],
                                   max_angular_velocity=[1e300] * 3)
    plant = BatchPlant(sets)
    sims = [Simulator(p) for p in sets]
    for _ in range(5):
        results = []
        for sim in sims:
            sim.command_torque((0.01, 0.0, -0.01))
            results.append(sim.step())
        out = plant.step(np.array([[0.01, 0.0, -0.01]] * 4).T)
        assert_same(out, results, plant)
    assert out.diverged.tolist() == [False, False, True, False]
    plant.reset([2])
    assert not plant.diverged.any() and tuple(plant.omega[:, 2]) == (1e200, 1e200, 0.0)


def test_a_batch_refuses_vehicles_that_cannot_share_one_arithmetic():
    base = vehicles(3, 4)
    with pytest.raises(ValueError, match='vehicle 1: step_size'):
        BatchPlant([base[0], base[1].with_changes(step_size=0.01), base[2]])
    with pytest.raises(ValueError, match='vehicle 2: the actuator lag'):
        BatchPlant([base[0], base[1], base[2].with_changes(actuator_time_constant=0.02)])
    with pytest.raises(ValueError, match='vehicle 1: the full inertia tensor'):
        BatchPlant([base[0], base[1].with_changes(inertia_products=[0.0001, 0.0, 0.0])])
    with pytest.raises(ValueError, match=r'shape \(3, 3\)'):
        BatchPlant(base).step(np.zeros((3, 2)))
