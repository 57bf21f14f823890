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


def test_closed_loop_demo_gives_the_offline_step_response_from_live_data(tmp_path, namespace):
    from quad_attitude_sim.tools import study
    exe = os.path.join(get_package_prefix(PACKAGE), 'lib', PACKAGE, 'demo')
    out = tmp_path / 'closed'
    # 2 s: the roll step at 0.5 s and its 1.5 s window.
    done = subprocess.run([exe, '--closed-loop', '--duration', '2.0', '--out', str(out),
                           '--namespace', namespace], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'Traceback' not in done.stdout + done.stderr
    for name in ('scenario', 'attitude_controller', 'attitude_sim'):
        assert f'{name} exited cleanly (status 0)' in done.stdout
        assert (out / f'{name}.log').exists()
    for name in figures.CLOSED_LOOP_FILES.values():
        assert (out / name).stat().st_size > 0
    with open(out / 'closed_loop_metrics.csv') as f:
        rows = {row[0]: row[1:] for row in list(csv.reader(f))[1:]}
    step_time, rise, overshoot, settling = (float(v) for v in rows['roll'][:4])
    assert step_time == 0.5
    offline = study.step_metrics(*offline_roll(), study.STEP_ANGLE)[0]
    # Live, the loop is the offline one shifted by when the setpoint arrived (up to a step
    # plus delivery), as long as each torque_cmd reaches attitude_sim before its next
    # tick; a late one under load changes a step or two. So: rise time (a difference,
    # free of the shift) within 2 steps, settling (from the scenario's 0.5 s) within 3,
    # overshoot within 1 % of the step.
    h = 0.0125
    assert abs(rise - offline['rise_time']) <= 2 * h
    assert abs(settling - offline['settling_time']) <= 3 * h
    assert abs(overshoot - offline['overshoot']) <= 1.0
    assert 'live    roll (step at 0.5 s)' in done.stdout
    assert 'offline roll (step at 0.5 s)' in done.stdout
    # The recorded setpoint is the scenario's profile at its stamps.
    header, setpoints = read(out / 'attitude_setpoint.csv')
    assert header[2:] == [f'quaternion_{a} [1]' for a in 'xyzw']
    profile = study.closed_loop_setpoint()
    start = min(int(r[1]) for r in setpoints)
    for r in setpoints:
        assert tuple(float(v) for v in r[2:]) == profile((int(r[1]) - start) * 1e-9)


def offline_roll():
    from quad_attitude_sim.core import params, quaternion
    from quad_attitude_sim.core.closed_loop import run_closed_loop
    from quad_attitude_sim.tools import study
    run = run_closed_loop(params.defaults(), params.controller_defaults(), 160,
                          attitude_setpoint=study.closed_loop_setpoint())
    return run.time, quaternion.to_euler_array(run.orientation), run.saturated
