"""The demo end to end: installed attitude_sim and scenario over DDS, figures from topics."""

import csv
import os
import subprocess

from ament_index_python.packages import get_package_prefix
import numpy as np

from quad_attitude_sim.core import profiles
from quad_attitude_sim.tools import figures
from quad_attitude_sim.tools.study import TIMESERIES_OMEGA0

PACKAGE = 'quad_attitude_sim'
DURATION_S = 1.0


def read(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_short_demo_run_writes_figures_from_the_recorded_topics(tmp_path, namespace):
    exe = os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE, 'demo')
    out = tmp_path / 'demo'
    done = subprocess.run([exe, '--duration', str(DURATION_S), '--out', str(out),
                           '--namespace', namespace], capture_output=True, text=True,
                          timeout=90)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'Traceback' not in done.stdout + done.stderr
    assert 'scenario exited cleanly (status 0)' in done.stdout
    assert 'attitude_sim exited cleanly (status 0)' in done.stdout
    assert 'recording' in done.stdout
    assert f'figures in {out}' in done.stdout

    # Figs. 2, 3 and 5 always; Fig. 4 exactly when angular_acceleration arrived.
    for name in ('angular_velocity', 'torque', 'kinetic_energy'):
        path = out / figures.TIMESERIES_FILES[name]
        assert path.stat().st_size > 0 and str(path) in done.stdout
    assert ((out / 'angular_acceleration.csv').exists()
            == (out / figures.TIMESERIES_FILES['angular_acceleration']).exists())
    for topic in ('applied_torque', 'angular_acceleration'):
        if not (out / f'{topic}.csv').exists():
            assert f'{topic}: no message arrived' in done.stdout

    # attitude_sim started from the time series' omega0: before the first torque only
    # omega_z is non-zero, and with omega_x = omega_y = 0 Euler's equations keep it so.
    header, rows = read(out / 'angular_velocity.csv')
    assert header == ['t [s]', 'stamp [ns]', 'angular_velocity_x [rad/s]',
                      'angular_velocity_y [rad/s]', 'angular_velocity_z [rad/s]']
    omega = np.array([[float(v) for v in r[2:]] for r in rows])
    t = np.array([float(r[0]) for r in rows])
    assert np.array_equal(omega[0], TIMESERIES_OMEGA0)
    assert np.all(omega[t < 0] == TIMESERIES_OMEGA0)
    assert np.any(omega[:, 0] != 0.0)       # and the torques then turned it
    # The node's step is 0.0125 s: about DURATION_S / 0.0125 samples while recording.
    assert np.count_nonzero(t >= 0) >= 0.5 * DURATION_S / 0.0125

    header, rows = read(out / 'kinetic_energy.csv')
    assert header == ['t [s]', 'stamp [ns]', 'data [J]']
    assert float(rows[0][2]) == 0.5 * 0.004 * 0.5 ** 2

    # What scenario published is the shipped sinusoid at the message's time since start.
    header, rows = read(out / 'torque_cmd.csv')
    assert header == ['t [s]', 'stamp [ns]', 'torque_cmd_x [N m]', 'torque_cmd_y [N m]',
                      'torque_cmd_z [N m]']
    sinusoid = profiles.from_dict({'profile': 'sinusoid'})
    start = int(rows[0][1])
    for row in rows[:-1]:
        assert tuple(float(v) for v in row[2:]) == sinusoid((int(row[1]) - start) * 1e-9)
    assert tuple(float(v) for v in rows[-1][2:]) == (0.0, 0.0, 0.0)
    assert (int(rows[-1][1]) - start) * 1e-9 >= DURATION_S
    for name in ('attitude_sim.log', 'scenario.log'):
        assert (out / name).exists()
