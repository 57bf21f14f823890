"""Every parameter rule, each way round."""

import math

import pytest

from quad_attitude_sim.core import params
from quad_attitude_sim.core.params import ParameterError, validate


def test_defaults_are_the_study_values():
    p = params.defaults()
    assert p.inertia == (0.002, 0.002, 0.004)
    assert p.max_torque == (0.1, 0.1, 0.1)
    assert p.max_angular_velocity == (30.0, 30.0, 30.0)
    assert p.step_size == 0.0125 and p.step_ns == 12_500_000
    assert p.initial_angular_velocity == (0.0, 0.0, 0.0)
    assert p.command_timeout == 0.5
    assert p.frame_id == 'base_link'
    assert (p.world_frame_id, p.tf_rate) == ('world', 50.0)


def test_specs_and_dataclass_cover_the_same_names():
    assert [s.name for s in params.PARAMETERS] == list(params.defaults().as_dict())


@pytest.mark.parametrize('name, value', [
    ('inertia', [0.002, 0.002, 0.004]),       # planar quadrotor: J_x + J_y == J_z exactly
    ('inertia', [0.001, 0.003, 0.004]),       # equality written in decimal, rounding aside
    ('inertia', [1.0, 1.0, 1.0]),
    ('inertia', (3, 4, 5)),                   # integers are numbers in the Python API
    ('max_torque', [0.0, 0.0, 0.0]),
    ('max_torque', [0.1, 2.0, 1e-9]),
    ('max_angular_velocity', [1e-6, 30.0, 1e6]),
    ('step_size', 0.1),
    ('step_size', 1e-6),
    ('initial_angular_velocity', [-100.0, 0.0, 1e3]),
    ('command_timeout', 0.0),
    ('command_timeout', 10.0),
    ('frame_id', 'body'),
    ('world_frame_id', 'map'),
    ('tf_rate', 0.0),
    ('tf_rate', 1000.0),
])
def test_valid_values_are_accepted(name, value):
    p = validate({name: value})
    got = getattr(p, name)
    if isinstance(value, str):
        assert got == value
    elif isinstance(value, (list, tuple)):
        assert got == tuple(float(v) for v in value)
    else:
        assert got == value


@pytest.mark.parametrize('name, value, rule', [
    ('inertia', [0.0, 0.002, 0.004], 'finite and > 0'),
    ('inertia', [-0.002, 0.002, 0.004], 'finite and > 0'),
    ('inertia', [math.nan, 0.002, 0.004], 'finite and > 0'),
    ('inertia', [math.inf, 0.002, 0.004], 'finite and > 0'),
    ('inertia', [0.002, 0.004], 'exactly 3 elements'),
    ('inertia', [0.002, 0.002, 0.004, 0.1], 'exactly 3 elements'),
    ('inertia', [0.001, 0.001, 0.004], 'J_x + J_y >= J_z'),
    ('inertia', [0.004, 0.001, 0.001], 'J_y + J_z >= J_x'),
    ('inertia', [0.001, 0.004, 0.001], 'J_z + J_x >= J_y'),
    ('inertia', 'heavy', 'list of 3 numbers'),
    ('inertia', 0.002, 'list of 3 numbers'),
    ('inertia', ['a', 'b', 'c'], 'list of 3 numbers'),
    ('max_torque', [-0.1, 0.1, 0.1], 'finite and >= 0'),
    ('max_torque', [0.1, math.inf, 0.1], 'finite and >= 0'),
    ('max_angular_velocity', [0.0, 30.0, 30.0], 'finite and > 0'),
    ('max_angular_velocity', [30.0, 30.0, math.inf], 'finite and > 0'),
    ('step_size', 0.0, '> 0 and <= 0.1'),
    ('step_size', -0.01, '> 0 and <= 0.1'),
    ('step_size', 0.2, '> 0 and <= 0.1'),
    ('step_size', math.nan, 'finite'),
    ('step_size', math.inf, 'finite'),
    ('step_size', '0.01', 'must be a number'),
    ('step_size', True, 'must be a number'),
    ('initial_angular_velocity', [math.nan, 0.0, 0.0], 'finite'),
    ('command_timeout', -1.0, '>= 0'),
    ('command_timeout', math.inf, 'finite'),
    ('frame_id', '', 'non-empty'),
    ('frame_id', 3, 'non-empty string'),
    ('world_frame_id', '', 'non-empty'),
    ('world_frame_id', 'base_link', "must differ from frame_id ('base_link')"),
    ('tf_rate', -1.0, '>= 0'),
    ('tf_rate', math.inf, 'finite'),
    ('tf_rate', 'fast', 'must be a number'),
    ('no_such_parameter', 1.0, 'unknown parameter'),
])
def test_invalid_values_name_parameter_value_and_rule(name, value, rule):
    with pytest.raises(ParameterError) as caught:
        validate({name: value})
    error = caught.value
    assert error.name == name
    assert f"'{name}'" in str(error)
    assert rule in str(error)
    assert repr(value) in str(error)


def test_with_changes_validates_and_never_modifies_the_original():
    p = params.defaults()
    q = p.with_changes(max_torque=[0.05, 0.05, 0.05])
    assert q.max_torque == (0.05, 0.05, 0.05) and p.max_torque == (0.1, 0.1, 0.1)
    with pytest.raises(ParameterError):
        p.with_changes(max_torque=[0.05, 0.05, 0.05], inertia=[1.0, 1.0, 3.0])
    assert p == params.defaults()
