"""A policy of observation mode sensors: the env's observation, its campaign, its study."""

import math
import os

import numpy as np
import pytest
from quad_attitude_sim import campaign
from quad_attitude_sim.campaign import controllers, runner, runs
from quad_attitude_sim.campaign.policy import Policy
from quad_attitude_sim.sim.params import ParameterError
from test_controllers import mlp

pytest.importorskip('onnxruntime')

# Level hold from sensors: for a small tilt from level the accelerometer's f / g =
# R^T e_z is (-pitch, roll, 1), so e_x = f_y (index 1) and e_y = -f_x (index 0); no
# yaw error (the field's yaw is left to the rate damping); the gyro at 6, 7, 8.
LEVEL = {'inputs': 16, 'error': (1, 0, None), 'rate': (6, 7, 8), 'sign': (1.0, -1.0, 0.0)}
HOLD = {'campaign': {'runs': 24, 'duration': 1.5, 'seed': 3, 'block': 12},
        'initial_angular_velocity': [{'uniform': [-1.0, 1.0]}, {'uniform': [-1.0, 1.0]}, 0.0],
        'setpoint': {'time': 0.0, 'roll': 0.0, 'pitch': 0.0, 'yaw': 0.0}}


def sensing(path, document=HOLD, observation='sensors'):
    return campaign.parse(dict(document, controller={'kind': 'policy', 'target': str(path),
                                                     'observation': observation}))


def test_the_sensors_observation_is_the_envs_bit_for_bit(tmp_path):
    import gymnasium
    import quad_attitude_sim.envs  # noqa: F401
    from quad_attitude_sim.campaign.controllers import parameters_of
    n = 32
    rng = np.random.default_rng(4)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    r = rng.normal(size=(n, 4))
    r /= np.linalg.norm(r, axis=1)[:, None]
    omega = rng.uniform(-2.0, 2.0, size=(n, 3))
    env = gymnasium.make_vec('quad_attitude_sim/Attitude-v0', num_envs=n,
                             vectorization_mode='vector_entry_point', observation='sensors')
    expected, _ = env.reset(seed=0, options={'orientation': q, 'angular_velocity': omega,
                                             'setpoint': r})
    fleet = env.unwrapped._fleet
    config = sensing(mlp(tmp_path / 'p.onnx', **LEVEL))
    policy = Policy(config.target, 'sensors')
    policy.reset(parameters_of(config, runs.columns(config, 0), np.zeros(n, dtype=int)))
    got = policy.observe(fleet.orientation.T.copy(), fleet.omega.T.copy(),
                         fleet.setpoint.T.copy())
    assert got.dtype == np.float32 and got.shape == (n, 16)
    assert np.array_equal(got, expected)


def test_a_sensors_policy_holds_level_and_replays_by_its_block(tmp_path):
    config = sensing(mlp(tmp_path / 'p.onnx', **LEVEL))
    controllers.check(config)
    done = campaign.run(config, str(tmp_path / 'out'), workers=1, figures=False)
    table = runner.read(done['results'])
    assert not any(table.column('controller_failed').to_pylist())
    final = np.array(table.column('final_error').to_pylist())
    rates = np.hypot(np.array(table.column('initial_angular_velocity.x').to_pylist()),
                     np.array(table.column('initial_angular_velocity.y').to_pylist()))
    # Uncontrolled, a run would turn by |omega_0| 1.5 s; the policy brings it back near level.
    assert np.all(final < 0.2 * rates * 1.5)
    import json
    state = json.loads((tmp_path / 'out' / 'campaign.json').read_text())
    row = campaign.row(done['results'], 17)
    again = controllers.replay(config, state['controller'], 17)
    for name in runs.FIGURES + ('controller_failed',):
        assert again[name] == row[name] or (np.isnan(again[name]) and np.isnan(row[name]))


@pytest.mark.parametrize('mode, inputs, outputs, size', [
    ('sensors', 9, 3, 16), ('sensors', 16, 4, 16), ('attitude_error', 16, 3, 9),
    ('attitude_error', 9, 4, 9)])
def test_a_policy_of_other_spaces_is_refused_naming_both_in_each_mode(
        mode, inputs, outputs, size, tmp_path):
    path = mlp(tmp_path / 'other.onnx', inputs, outputs,
               **({'error': (1, 0, None), 'rate': (6, 7, 8)} if inputs == 16 else {}))
    config = sensing(path, observation=mode)
    with pytest.raises(ParameterError) as error:
        campaign.run(config, str(tmp_path / 'out'), workers=1, figures=False)
    text = str(error.value)
    assert f"['batch', {inputs}]" in text and f"['batch', {outputs}]" in text
    assert (f"the env task's observation Box(({size},), float32) and action "
            f'Box(-1, 1, (3,), float32) (observation {mode})') in text
    assert not (tmp_path / 'out').exists()


def test_a_sensors_policy_rejects_the_gust_in_the_rejection_study(tmp_path, monkeypatch):
    from quad_attitude_sim.campaign import single
    from quad_attitude_sim.cli import study
    from quad_attitude_sim.cli.study import common
    path = mlp(tmp_path / 'p.onnx', **LEVEL)
    spec = single.parse_option(f'policy:{path}', observation='sensors')
    single.probe(spec)
    result = study.rejection(common.Setup(out=str(tmp_path / 'out'), flown=spec))
    # The gust turns the body by a few degrees; the policy brings it back within 1 degree.
    assert 0.5 < result.numbers['gust_peak_deg'] < 20.0
    assert math.isfinite(result.numbers['gust_recovery_s'])
    assert result.summary[0].startswith(f'controller: policy {path}, observation sensors')
    assert os.path.exists(tmp_path / 'out' / 'rejection_gust.png')


ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))


def test_the_shipped_ppo_policy_flies_its_campaign(monkeypatch):
    # examples/ppo_attitude.onnx, trained by examples/train_ppo.py (docs/campaigns.md).
    import yaml
    monkeypatch.chdir(ROOT)
    with open(os.path.join('examples', 'ppo_campaign.yaml')) as f:
        document = yaml.safe_load(f)
    document['campaign'].update(runs=64, block=64)
    config = campaign.parse(document)
    controllers.check(config)
    table = controllers.evaluate_block(config, 0)
    assert table['passed'].all() and not table['controller_failed'].any()


def test_the_ppo_training_script_says_what_it_needs_without_torch():
    import importlib.util
    import subprocess
    import sys
    if importlib.util.find_spec('torch') is not None:
        pytest.skip('torch is installed here: the script would train')
    done = subprocess.run([sys.executable, os.path.join(ROOT, 'examples', 'train_ppo.py'),
                           '--timesteps', '64'], capture_output=True, text=True, cwd=ROOT,
                          env=dict(os.environ, PYTHONPATH=ROOT), timeout=300)
    assert done.returncode == 2
    assert 'needs torch and stable-baselines3' in done.stderr
    assert 'examples/requirements-ppo.txt' in done.stderr
