"""The demo end to end: installed attitude_sim and scenario over DDS, figures from topics."""

import csv
import math
import os
import subprocess

from ament_index_python.packages import get_package_prefix
import numpy as np
import pytest

from quad_attitude_sim.core import params, profiles, quaternion
from quad_attitude_sim.core.closed_loop import run_closed_loop
from quad_attitude_sim.tools import figures, study
from quad_attitude_sim.tools.study import TIMESERIES_OMEGA0

PACKAGE = 'quad_attitude_sim'
DURATION_S = 1.0
STEP_NS = 12_500_000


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
    assert float(rows['roll'][0]) == 0.5
    assert all(math.isnan(float(v)) for v in rows['pitch'][1:])   # after the 2 s run
    # Live, a step runs as offline when attitude_sim took it with the answer to the state
    # before it: applied_torque stamped t_k+1 is torque_cmd stamped t_k (saturated). Then
    # the live loop is the offline one, bit for bit, shifted to the step at which the
    # setpoint arrived; a late answer under load (a step taken with the previous command)
    # changes the trajectory, as real time over DDS may.
    states = stamped_rows(out / 'imu.csv')
    commands = stamped_rows(out / 'torque_cmd.csv')
    applied = stamped_rows(out / 'applied_torque.csv')
    stamps = sorted(states)
    first = next(s for s in stamps if s in commands and any(commands[s]))   # the setpoint
    window = [s for s in stamps if first <= s < first + round(1.4 / 0.0125) * STEP_NS]
    assert len(window) > 100
    on_time = [s + STEP_NS in applied and s in commands
               and applied[s + STEP_NS] == tuple(min(max(c, -0.1), 0.1) for c in commands[s])
               for s in window]
    roll = quaternion.to_euler_array([states[s][:4] for s in window])[:, 0]
    run = offline_roll()
    k0 = round(0.5 / 0.0125)
    offline = quaternion.to_euler_array(run[3])[k0:k0 + len(window), 0]
    assert roll[-1] == pytest.approx(study.STEP_ANGLE, abs=math.radians(1.0))   # it got there
    if all(on_time):
        assert np.array_equal(roll, offline)
    print(f'[demo] closed loop: {sum(on_time)} of {len(on_time)} steps of the roll window took '
          'their answer in time' + (', so the live trajectory is the offline one bit for bit'
                                    if all(on_time) else '; the rest ran late under load'))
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
    """Return (t, euler, saturated, orientation) of the offline loop over the roll step."""
    run = run_closed_loop(params.defaults(), params.controller_defaults(), 240,
                          attitude_setpoint=study.closed_loop_setpoint())
    return run.time, quaternion.to_euler_array(run.orientation), run.saturated, run.orientation


def stamped_rows(path):
    """Return {stamp ns: values} of a demo CSV."""
    _, rows = read(path)
    return {int(r[1]): tuple(float(v) for v in r[2:]) for r in rows}
