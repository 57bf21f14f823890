"""A campaign of the user's controller: the numpy cascade, bad controllers, replay."""

import json
import os
import subprocess
import sys

import distributed
import numpy as np
import pytest
from quad_attitude_sim import campaign
from quad_attitude_sim.campaign import controllers, runner, runs
from quad_attitude_sim.control import metrics
from quad_attitude_sim.sim.params import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
HERE = 'user_controllers'
CASCADE = 'examples.numpy_cascade:NumpyCascade'

# Every model the campaign samples, mixed within the block: the tensor (products zero
# half the time), the lag (off a third of the time), the gyro, a gust, the gains.
MODELS = {
    'campaign': {'runs': 64, 'duration': 2.0, 'seed': 5, 'block': 64},
    'inertia': {'scale': {'uniform': [0.8, 1.2]}, 'ratio': {'uniform': [0.9, 0.97]},
                'products': [{'uniform': [-2e-5, 2e-5], 'zero': 0.5}, 0.0, 0.0]},
    'actuator_time_constant': {'uniform': [0.00625, 0.03], 'zero': 0.35},
    'gyro': {'noise_density': {'uniform': [0.0, 2e-4], 'zero': 0.3},
             'bias_random_walk': 3.88e-5, 'bias': [{'uniform': [-0.005, 0.005]}, 0.0, 0.0]},
    'initial_angular_velocity': [{'uniform': [-1.0, 1.0]}, {'uniform': [-1.0, 1.0]}, 0.0],
    'disturbance': {'profile': 'gust', 'torque': [{'uniform': [-0.05, 0.05]}, 0.02, 0.0],
                    'start': {'uniform': [0.1, 0.6]}, 'duration': {'uniform': [0.05, 0.2]}},
    'setpoint': {'time': 0.5, 'roll': {'uniform': [-0.8, 0.8]},
                 'pitch': {'uniform': [-0.8, 0.8]}, 'yaw': {'uniform': [-0.5, 0.5]}},
    'gains': {'rate_gain': [{'uniform': [0.03, 0.1]}, 0.06, 0.14],
              'rate_integral_gain': [{'uniform': [0.0, 0.5]}, 0.28, 0.56]},
    'pass': {'settling_time': 1.0, 'saturation_time': 0.5},
}
SMALL = {'campaign': {'runs': 12, 'duration': 0.6, 'seed': 1, 'block': 6},
         'setpoint': {'time': 0.1, 'roll': {'uniform': [-0.5, 0.5]}}}


def flying(document, target, **section):
    return dict(document, controller=dict(section, kind='python', target=target))


def assert_within_1e_9(reference, mine):
    """Assert every figure of table mine is reference's: flags equal, values within 1e-9."""
    for name in runs.FIGURES:
        a, b = np.asarray(reference[name]), np.asarray(mine[name])
        if a.dtype == bool:
            assert np.array_equal(a, b), name
            continue
        # NaN (a figure not reached) and -inf (a margin) must agree exactly.
        finite = np.isfinite(a)
        assert np.array_equal(finite, np.isfinite(b)), name
        assert np.array_equal(a[~finite], b[~finite], equal_nan=True), name
        assert np.all(np.abs(a[finite] - b[finite]) <= 1e-9), (name, np.abs(a - b).max())


def numpy_cascade_within_1e_9(document):
    """Fly document's block 0 by the reference and by the numpy cascade; assert within 1e-9."""
    reference = runs.evaluate(campaign.parse(document), 0)
    config = campaign.parse(flying(document, CASCADE))
    controllers.check(config)
    mine = controllers.evaluate_block(config, 0)
    assert not mine['controller_failed'].any()
    assert_within_1e_9(reference, mine)
    return reference


@pytest.fixture(scope='module')
def reference():
    return runs.evaluate(campaign.parse(MODELS), 0)


def test_the_numpy_cascade_flies_the_compiled_cascades_campaign_within_1e_9(reference):
    # Not bits: numpy's sqrt of a sum and arctan2 are not hypot4 and libm's atan2, an ulp
    # or so per sample; the stable loop keeps the difference near rounding.
    config = campaign.parse(flying(MODELS, CASCADE))
    controllers.check(config)
    mine = controllers.evaluate_block(config, 0)
    assert not mine['controller_failed'].any()
    assert_within_1e_9(reference, mine)
    # The campaign flies every model and both outcomes, or the test would show little.
    assert reference['clamped'].any() or reference['saturation_time'].max() > 0.0
    assert 0 < reference['passed'].sum() < len(reference['passed'])


@pytest.mark.parametrize('target, says', [
    ('no_such_module_of_anyone:Cascade', 'does not import: ModuleNotFoundError'),
    (f'{HERE}:Missing', f'module {HERE} has no Missing'),
    (f'{HERE}:not_a_class', 'must name a class'),
    (f'{HERE}:WrongSignature', 'update must be update(self, t, attitude, rate, setpoint)'),
    (f'{HERE}:WrongShape', 'returned shape (2, 4) dtype float64: it must return torque (2, 3)'),
    (f'{HERE}:WrongDtype', 'returned shape (2, 3) dtype float32: it must return torque (2, 3) '
                           'float64'),
    (f'{HERE}:WrongSaturated', 'saturated as shape (2,) dtype float64: it must be (2,) bool'),
])
def test_a_bad_controller_is_refused_before_any_block_runs_naming_it(target, says, tmp_path):
    config = campaign.parse(flying(SMALL, target))
    out = tmp_path / 'out'
    with pytest.raises(ParameterError) as error:
        campaign.run(config, str(out), workers=1, figures=False)
    assert says in str(error.value)
    assert "'controller.target'" in str(error.value) and target in str(error.value)
    assert not (out / 'campaign.json').exists() and not (out / 'parts').exists()


@pytest.mark.parametrize('section, key, says', [
    ({'kind': 'compiled'}, 'controller.target', 'must be module:function'),
    ({'kind': 'policy'}, 'controller.target', 'path of an ONNX file'),
    ({'kind': 'neural'}, 'controller.kind', 'must be one of reference, python, compiled, policy'),
    ({'kind': 'python'}, 'controller.target', 'must be module:Class'),
    ({'kind': 'python', 'target': 'nocolon'}, 'controller.target', 'must be module:Class'),
    ({'kind': 'reference', 'target': 'a:B'}, 'controller.target', 'only for a controller'),
    ({'kind': 'python', 'target': 'a:B', 'output': 'motors'}, 'controller.output',
     'only the reference cascade allocates to the rotors'),
    ({'kind': 'python', 'target': 'a:B', 'parameters': {'gain': {'uniform': [1.0]}}},
     'controller.parameters.gain.uniform', 'must be [low, high]'),
])
def test_a_bad_controller_section_is_refused_naming_the_key(section, key, says):
    with pytest.raises(ParameterError) as error:
        campaign.parse(dict(SMALL, controller=section))
    assert f"'{key}'" in str(error.value) and says in str(error.value)


def test_the_option_replaces_the_files_kind_and_target(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('controller: {kind: python, target: "a:B", anti_windup: false}\n')
    config = campaign.load(str(path), controller='reference')
    assert (config.kind, config.target, config.controller.anti_windup) == (
        'reference', None, False)
    config = campaign.load(str(path), controller=f'python:{CASCADE}')
    assert (config.kind, config.target) == ('python', CASCADE)
    assert campaign.load(str(path)).target == 'a:B'


def test_sampled_controller_parameters_reach_reset_and_no_saturation_is_null():
    document = flying(SMALL, f'{HERE}:Damper',
                      parameters={'gain': {'uniform': [0.001, 0.004]}})
    config = campaign.parse(document)
    cols = controllers.evaluate_block(config, 1)
    gains = cols['parameters.gain']
    assert gains.min() >= 0.001 and gains.max() <= 0.004 and len(set(gains)) == 6
    # The reference columns are drawn first, so they are the reference campaign's.
    plain = runs.columns(campaign.parse(SMALL), 1)
    assert all(np.array_equal(plain[k], cols[k]) for k in plain)
    assert np.isnan(cols['saturation_time']).all()
    assert np.isfinite(cols['final_error']).all()
    with pytest.raises(ParameterError, match='saturation_time.*does not return it'):
        controllers.check(campaign.parse(dict(document, **{'pass': {'saturation_time': 0.1}})))


def test_a_controller_that_gives_nan_for_a_run_fails_that_run_and_the_campaign_goes_on():
    cols = controllers.evaluate_block(campaign.parse(flying(SMALL, f'{HERE}:FailsOnRun')), 0)
    assert cols['controller_failed'].tolist() == [i == 3 for i in range(6)]
    assert not cols['passed'][3] and cols['passed'][[0, 1, 2, 4, 5]].all()
    assert not cols['diverged'].any()
    assert np.isfinite(cols['final_error']).all()


def module(tmp_path, gain):
    (tmp_path / 'mine').mkdir(exist_ok=True)
    path = tmp_path / 'mine' / 'tuned.py'
    path.write_text('import numpy as np\n\n\nclass Pd:\n'
                    '    def reset(self, parameters):\n        pass\n\n'
                    '    def update(self, t, attitude, rate, setpoint):\n'
                    f'        error = setpoint[:, :3] * np.sign(setpoint[:, 3:]) - attitude[:, :3]'
                    f'\n        return {gain} * error - 0.004 * rate\n')
    return path


def test_a_python_run_replays_by_its_block_and_a_changed_source_is_refused(
        tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    path = module(tmp_path, 0.05)
    config = campaign.parse(flying(SMALL, 'mine.tuned:Pd'))
    out = tmp_path / 'out'
    done = campaign.run(config, str(out), workers=1, figures=False)
    assert any('saturation_time is null' in line for line in done['lines'])
    state = json.loads((out / 'campaign.json').read_text())
    assert state['controller']['kind'] == 'python' and state['controller']['source'] == str(
        path)
    row = campaign.row(done['results'], 8)
    again = controllers.replay(config, state['controller'], 8)
    for name in runs.FIGURES + ('controller_failed',):
        assert again[name] == row[name] or (np.isnan(again[name]) and np.isnan(row[name]))
    assert again['final_error'] == row['final_error'] > 0.0
    module(tmp_path, 0.06)
    with pytest.raises(ParameterError, match='changed since the campaign ran'):
        controllers.replay(config, state['controller'], 8)
    with pytest.raises(ParameterError, match='another controller'):
        campaign.run(config, str(out), workers=1, figures=False, resume=True)


def test_study_campaign_flies_the_cascade_and_replays_a_run_over_the_command_line(tmp_path):
    path = tmp_path / 'c.yaml'
    import yaml
    path.write_text(yaml.safe_dump(SMALL))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [ROOT] + os.environ.get('PYTHONPATH', '').split(os.pathsep)))
    study = [sys.executable, '-m', 'quad_attitude_sim.cli.study']
    out = str(tmp_path / 'out')
    done = subprocess.run(study + ['campaign', '--config', str(path), '--out', out,
                                   '--workers', '1', '--quiet', '--no-figures',
                                   '--controller', f'python:{CASCADE}'],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f'controller: python {CASCADE}' in done.stdout
    replay = subprocess.run(study + ['campaign-replay', '--out', out, '--index', '7'],
                            cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert replay.returncode == 0, replay.stderr
    assert 'equals the campaign row bit for bit: yes' in replay.stdout
    bad = subprocess.run(study + ['campaign', '--config', str(path), '--out', out + '2',
                                  '--controller', 'python:examples.nothing:Here'],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and 'does not import' in bad.stderr
    assert not os.path.exists(out + '2')


def test_a_python_campaign_is_the_same_table_on_one_and_two_workers(tmp_path):
    config = campaign.parse(flying(SMALL, CASCADE))
    one = campaign.run(config, str(tmp_path / 'one'), workers=1, figures=False)
    with runner.local_cluster(2, processes=False) as local, distributed.Client(local) as client:
        two = campaign.run(config, str(tmp_path / 'two'), client=client, figures=False)
    assert runner.read(two['results']).equals(runner.read(one['results']))
    assert metrics.FIELDS[0] in runner.read(one['results']).column_names


GEOMETRIC = {'kind': 'compiled', 'target': 'examples.geometric_law:law',
             'parameters': {'k_R': [{'uniform': [0.4, 0.8]}, {'uniform': [0.4, 0.8]}, 0.5],
                            'k_omega': [0.06, 0.06, 0.1]}}


def test_the_cascade_as_a_compiled_law_is_the_reference_campaign_bit_for_bit(reference):
    # The law calls the kernel's own functions for one vehicle: the same bits.
    config = campaign.parse(dict(MODELS, controller={
        'kind': 'compiled', 'target': 'examples.compiled_cascade:law'}))
    controllers.check(config)
    mine = controllers.evaluate_block(config, 0)
    assert not mine['controller_failed'].any()
    for name in runs.FIGURES:
        a, b = np.asarray(reference[name]), np.asarray(mine[name])
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == 'f'), name


def test_the_geometric_law_flies_its_campaign_and_a_run_replays_alone(tmp_path):
    document = dict(MODELS, controller=GEOMETRIC)
    config = campaign.parse(document)
    done = campaign.run(config, str(tmp_path), workers=1, figures=False)
    table = runner.read(done['results'])
    assert not any(table.column('diverged').to_pylist())
    assert not any(table.column('controller_failed').to_pylist())
    # Lee et al.'s law holds the step: most runs settle within the configuration's 1 s.
    assert done['summary']['passed'] >= 0.9 * config.runs
    state = json.loads((tmp_path / 'campaign.json').read_text())
    assert state['controller']['target'] == GEOMETRIC['target']
    for index in (0, 37):
        row = campaign.row(done['results'], index)
        again = controllers.replay(config, state['controller'], index)
        for name in runs.FIGURES + ('controller_failed',):
            assert again[name] == row[name] or (np.isnan(again[name]) and np.isnan(row[name]))


def law_module(tmp_path, gain):
    (tmp_path / 'laws').mkdir(exist_ok=True)
    path = tmp_path / 'laws' / 'damping.py'
    path.write_text('import numba\n\nPARAMETERS = ()\nSTATE = 0\n\n\n@numba.njit\n'
                    'def law(t, x, p, s, u):\n'
                    f'    u[0], u[1], u[2] = -{gain} * x[4], -{gain} * x[5], -{gain} * x[6]\n'
                    '    return False\n')
    return path


def test_an_edited_law_module_compiles_a_kernel_of_its_own(tmp_path, monkeypatch):
    import importlib
    from quad_attitude_sim.control import fused
    monkeypatch.syspath_prepend(str(tmp_path))
    law_module(tmp_path, 0.002)
    # The damper's gain sets where the initial rate leaves the body.
    config = campaign.parse(dict(SMALL, initial_angular_velocity=[0.5, -0.3, 0.2],
                                 controller={'kind': 'compiled', 'target': 'laws.damping:law'}))
    first = controllers.evaluate_block(config, 0)
    module = importlib.import_module('laws.damping')
    loop, key = fused.kernel(module.law, module)
    assert sum(loop.stats.cache_misses.values()) + sum(loop.stats.cache_hits.values()) == 1
    law_module(tmp_path, 0.004)
    importlib.reload(module)
    again, other = fused.kernel(module.law, module)
    assert other != key and again is not loop and not again.signatures
    second = controllers.evaluate_block(config, 0)
    assert again.signatures and not np.array_equal(first['final_error'],
                                                   second['final_error'])
    assert os.path.exists(os.path.join(again.stats.cache_path, f'fused.law_rows-{other}.nbi'))


@pytest.mark.parametrize('body, says', [
    ('def law(t, x, p, s, u):\n    return False\n', 'numba-compiled function'),
    ('import numba\n\n\n@numba.njit\ndef law(t, x, p):\n    return False\n',
     'wrong signature'),
    ('import numba\nSTATE = 0\n\n\n@numba.njit\ndef law(t, x, p, s, u):\n'
     '    return False\n', 'PARAMETERS'),
    ('import numba\nPARAMETERS = ("parameters.k",)\nSTATE = 0\n\n\n@numba.njit\n'
     'def law(t, x, p, s, u):\n    return False\n', 'PARAMETERS name parameters.k'),
    ('import numba\nPARAMETERS = ()\nSTATE = 0\n\n\n@numba.njit\n'
     'def law(t, x, p, s, u):\n    u[0] = 1.0\n    return 1.0\n', 'returned float'),
    ('import numba\nPARAMETERS = ()\nSTATE = 0\nATTITUDE_ERROR = 1\n\n\n@numba.njit\n'
     'def law(t, x, p, s, u):\n    return False\n', 'must give ATTITUDE_ERROR as True'),
])
def test_a_bad_law_is_refused_before_any_block_runs(body, says, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / 'badlaws').mkdir()
    name = f'law_{abs(hash(body)) % 10 ** 8}'
    (tmp_path / 'badlaws' / f'{name}.py').write_text(body)
    config = campaign.parse(dict(SMALL, controller={'kind': 'compiled',
                                                    'target': f'badlaws.{name}:law'}))
    with pytest.raises(ParameterError) as error:
        campaign.run(config, str(tmp_path / 'out'), workers=1, figures=False)
    assert says in str(error.value) and f'badlaws.{name}:law' in str(error.value)
    assert not (tmp_path / 'out').exists()


def test_the_attitude_error_a_law_is_given_is_the_kernels_from_python_too():
    # fused.inputs (the studies' and the probe's x) against the kernel's own error and
    # scale passes, every bit: tilted, upside down (the shorter way round flips q_e), a
    # zero rotation (scale 0) and an unnormalised attitude.
    import numba
    from quad_attitude_sim.control import batch, fused
    rng = np.random.default_rng(3)
    q = rng.normal(size=(4, 64))
    q[:, 0], q[:, 1], q[:, 2] = (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, -1.0), (0.0, 0.0, 0.0, 3.0)
    target = rng.normal(size=(4, 64))
    target /= np.linalg.norm(target, axis=0)
    target[:, 0] = target[:, 2] = (0.0, 0.0, 0.0, 1.0)
    run = batch.Run(1, 1, np.zeros(64), target, 0.02, 1.0)

    @numba.njit
    def passes(q, run, rows):
        batch._error_chunk(0.5, q, run, rows[0:4], 0, q.shape[1])
        batch._scale_chunk(rows[0:4], rows[4], 0, q.shape[1])
    rows = np.empty((5, 64))
    passes(q, run, rows)
    for i in range(64):
        x = fused.inputs(q[:, i], (0.1, 0.2, 0.3), target[:, i], fused.ERROR_INPUTS)
        assert x.shape == (16,) and x[11:16].tobytes() == rows[:, i].tobytes(), i
    assert rows[4, 0] == 0.0 and rows[3].min() >= 0.0
    assert fused.inputs(q[:, 3], (0.1, 0.2, 0.3), target[:, 3]).shape == (11,)


def mlp(path, inputs=9, outputs=3, kp=6.0, kd=0.6, error=(0, 1, 2), rate=(3, 4, 5),
        sign=(1.0, 1.0, 1.0)):
    """
    Write a small ONNX MLP: action_j = -tanh(kp e_j + kd omega_j), through 8 tanh units.

    e_j is sign[j] times the observation's value at error[j] (None: no such term) and
    omega_j its value at rate[j]: the attitude_error observation's by default.
    """
    import onnx
    from onnx import helper, numpy_helper
    first = np.zeros((inputs, 8), dtype=np.float32)
    for j in range(3):
        if error[j] is not None:
            first[error[j], j], first[error[j], 3 + j] = sign[j] * kp, -sign[j] * kp
        first[rate[j], j], first[rate[j], 3 + j] = kd, -kd
    second = np.zeros((8, outputs), dtype=np.float32)
    for j in range(min(3, outputs)):
        second[j, j], second[3 + j, j] = -0.5, 0.5
    graph = helper.make_graph(
        [helper.make_node('MatMul', ['obs', 'w1'], ['a']), helper.make_node('Tanh', ['a'], ['h']),
         helper.make_node('MatMul', ['h', 'w2'], ['action'])], 'policy',
        [helper.make_tensor_value_info('obs', onnx.TensorProto.FLOAT, ['batch', inputs])],
        [helper.make_tensor_value_info('action', onnx.TensorProto.FLOAT, ['batch', outputs])],
        [numpy_helper.from_array(first, 'w1'), numpy_helper.from_array(second, 'w2')])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid('', 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return str(path)


def test_a_policy_flies_its_campaign_replays_by_its_block_and_a_changed_file_is_refused(
        tmp_path):
    pytest.importorskip('onnxruntime')
    path = mlp(tmp_path / 'policy.onnx')
    document = dict(SMALL, controller={'kind': 'policy', 'target': path})
    config = campaign.parse(document)
    out = tmp_path / 'out'
    done = campaign.run(config, str(out), workers=1, figures=False)
    table = runner.read(done['results'])
    assert not any(table.column('controller_failed').to_pylist())
    assert not any(table.column('diverged').to_pylist())
    # The PD policy turns the body toward every step: the error at the end is a fraction
    # of the step's angle.
    final = np.array(table.column('final_error').to_pylist())
    roll = np.abs(np.array(table.column('setpoint.roll').to_pylist()))
    assert np.all(final < 0.5 * roll)
    state = json.loads((out / 'campaign.json').read_text())
    assert state['controller']['kind'] == 'policy' and state['controller']['source'] == path
    row = campaign.row(done['results'], 9)
    again = controllers.replay(config, state['controller'], 9)
    for name in runs.FIGURES + ('controller_failed',):
        assert again[name] == row[name] or (np.isnan(again[name]) and np.isnan(row[name]))
    mlp(tmp_path / 'policy.onnx', kp=5.0)
    with pytest.raises(ParameterError, match='changed since the campaign ran'):
        controllers.replay(config, state['controller'], 9)


@pytest.mark.parametrize('inputs, outputs', [(7, 3), (9, 4)])
def test_a_policy_of_other_spaces_is_refused_naming_both(inputs, outputs, tmp_path):
    pytest.importorskip('onnxruntime')
    path = mlp(tmp_path / 'other.onnx', inputs, outputs)
    config = campaign.parse(dict(SMALL, controller={'kind': 'policy', 'target': path}))
    with pytest.raises(ParameterError) as error:
        campaign.run(config, str(tmp_path / 'out'), workers=1, figures=False)
    text = str(error.value)
    assert f"['batch', {inputs}]" in text and f"['batch', {outputs}]" in text
    assert "the env task's observation Box((9,), float32) and action Box(-1, 1, (3,)" in text
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('section, says', [
    ({'kind': 'policy', 'target': 'p.onnx', 'observation': 'pixels'}, 'must be one of'),
    ({'kind': 'python', 'target': 'a:B', 'observation': 'attitude_error'}, 'only for kind'),
])
def test_a_policys_observation_mode_is_checked(section, says):
    with pytest.raises(ParameterError, match=says) as error:
        campaign.parse(dict(SMALL, controller=section))
    assert "'controller.observation'" in str(error.value)
