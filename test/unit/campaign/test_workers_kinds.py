"""The table of a campaign is the same on 1, 2 and 4 workers, for every controller kind."""

import os

import distributed
import pytest
from quad_attitude_sim import campaign
from quad_attitude_sim.campaign import runner
from test_controllers import mlp

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
# 4 blocks of 64 runs of 1 s: the gyro's noise (off for a third of the runs) and a gust
# vary within each block, so a block's runs are not all alike; the ideal plant otherwise
# (one compiled signature per kind).
SMALL = {
    'campaign': {'runs': 256, 'duration': 1.0, 'seed': 11, 'block': 64},
    'inertia': {'scale': {'uniform': [0.8, 1.2]}},
    'gyro': {'noise_density': {'uniform': [0.0, 2e-4], 'zero': 0.3}},
    'initial_angular_velocity': [{'uniform': [-0.5, 0.5]}, 0.0, 0.0],
    'disturbance': {'profile': 'gust', 'torque': [{'uniform': [-0.03, 0.03]}, 0.0, 0.0],
                    'start': {'uniform': [0.2, 0.6]}, 'duration': 0.1},
    'setpoint': {'time': 0.1, 'roll': {'uniform': [-0.5, 0.5]}},
}
SENSORS = {'inputs': 16, 'error': (1, 0, None), 'rate': (6, 7, 8), 'sign': (1.0, -1.0, 0.0)}


def controller(kind, tmp_path):
    if kind == 'reference':
        return {}
    if kind == 'python':
        return {'kind': 'python', 'target': 'examples.numpy_cascade:NumpyCascade'}
    if kind == 'compiled':
        return {'kind': 'compiled', 'target': 'examples.geometric_law:law',
                'parameters': {'k_R': [0.6, 0.6, 0.5], 'k_omega': [0.06, 0.06, 0.1]}}
    pytest.importorskip('onnxruntime')
    if kind == 'policy':
        return {'kind': 'policy', 'target': mlp(tmp_path / 'policy.onnx')}
    return {'kind': 'policy', 'target': mlp(tmp_path / 'sensors.onnx', **SENSORS),
            'observation': 'sensors'}


@pytest.fixture(scope='module')
def clusters():
    # 2 worker processes (each imports the controller itself) and 4 worker threads.
    with runner.local_cluster(2) as two, distributed.Client(two) as client_two, \
            runner.local_cluster(4, processes=False) as four, \
            distributed.Client(four) as client_four:
        yield {2: client_two, 4: client_four}


@pytest.mark.parametrize('kind', ['reference', 'python', 'compiled', 'policy',
                                  'policy-sensors'])
def test_the_table_is_the_same_on_one_two_and_four_workers(kind, clusters, tmp_path,
                                                           monkeypatch):
    monkeypatch.chdir(ROOT)
    config = campaign.parse(dict(SMALL, controller=controller(kind, tmp_path)))
    one = runner.read(campaign.run(config, str(tmp_path / 'one'), workers=1,
                                   figures=False)['results'])
    assert one.num_rows == config.runs
    for workers, client in clusters.items():
        other = campaign.run(config, str(tmp_path / str(workers)), client=client,
                             figures=False)
        assert runner.read(other['results']).equals(one), (kind, workers)
