"""The estimation study: its figures, and its printed metrics against the issue's targets."""

import io
import os

from quad_attitude_sim.cli import study
from quad_attitude_sim.sim import params
import yaml

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'config')


def test_the_study_noise_is_the_shipped_real_imu_file():
    with open(os.path.join(CONFIG, 'imu_adis16448.yaml')) as f:
        shipped = params.node_section(yaml.safe_load(f), 'attitude_sim')
    assert shipped == study.REAL_IMU


def test_estimation_study_meets_the_targets_and_writes_its_figures(tmp_path):
    stream = io.StringIO()
    # The default 2000 s of Allan record, 160,000 samples: at tau = 100 h some 1,600
    # clusters, so one estimate scatters by about 2 % (the seed is fixed).
    (result,) = study.run('estimation', study.Setup(out=str(tmp_path)), stream)
    n = result.numbers
    assert n['convergence']['largest_after_5s_deg'] <= 1.0
    assert n['convergence']['within_1_deg_from_s'] <= 5.0
    assert n['hover']['largest_deg'] <= 1.0
    drift = n['yaw_drift_deg']
    assert abs(drift['without magnetometer']) > 40.0 > 1.0 > abs(drift['with magnetometer'])
    loop = n['closed_loop']
    assert loop['on the estimate (imu/data)']['hold_largest_deg'] <= 2.0
    assert loop['on the truth (imu)']['hold_largest_deg'] <= 2.0
    for sensor in ('accelerometer', 'magnetometer'):
        allan = n[f'allan_{sensor}']
        assert allan['largest_relative_deviation'] <= 0.05
        assert all(abs(s + 0.5) <= 0.05 for s in allan['slope'])
    for name in ('convergence', 'yaw', 'closed_loop', 'allan_accelerometer',
                 'allan_magnetometer'):
        assert (tmp_path / f'estimation_{name}.png').stat().st_size > 10_000
    assert 'convergence from a 30 degree wrong start' in stream.getvalue()
