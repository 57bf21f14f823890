"""
The rotors' studies.

authority (the torque polytope), motor-saturation (the 30 degree steps with
the rotors in the loop) and faults (a weak and a lost motor).
"""

import csv
import math
import os

import numpy as np

from .common import (
    _failed_lines, _flown_line, _maker, _out, _steps, _vec, _write_csv, DURATIONS,
    FAULT_EFFICIENCY, FAULT_MOTOR, FAULT_TIME,
    POLYTOPE_DIRECTIONS, POLYTOPE_THRUSTS, Result, STEP_ANGLE)
from .loop import _loop_line, _metric_text, closed_loop_setpoint, step_metrics
from .. import figures
from ...control import params as control_params
from ...control.closed_loop import run_closed_loop
from ...physics import quaternion
from ...sim import params, profiles
from ...sim.simulator import Simulator

_MIXER = tuple(spec.name for spec in params.MIXER_PARAMETERS)


def rotor_params(setup):
    """
    Return (SimParams, ControllerParams) of the rotor studies: a vehicle in motors mode.

    The vehicle is --params's (switched to actuation motors if it is not), else the
    seed's body with its rotors (the parameters' defaults); it starts at rest with its
    rotors at the hover allocation. The controller is --controller's, else the defaults,
    with output motors and the vehicle's own (healthy) mixer for its allocation.
    """
    from ...control.allocation import Allocator
    sim = (setup.node_params or params.defaults()).with_changes(actuation='motors')
    if setup.node_params is None:
        sim = sim.with_changes(inertia=list(setup.inertia))
    base = setup.controller or control_params.controller_defaults()
    values = {name: getattr(sim, name) for name in _MIXER}
    controller = base.with_changes(output='motors',
                                   **{k: list(v) if isinstance(v, tuple) else v
                                      for k, v in values.items()})
    hover = Allocator.of(sim).allocate((0.0, 0.0, 0.0), controller.hover_thrust).speeds
    return sim.with_changes(initial_rotor_speeds=list(hover)), controller


def _rotor_line(sim, controller):
    return (f'{sim.rotor_geometry}, k_f {sim.thrust_coefficient:g} N/(rad/s)$^2$, k_m '
            f'{sim.drag_coefficient:g} N m/(rad/s)$^2$, speeds {sim.rotor_min_speed:g} to '
            f'{sim.rotor_max_speed:g} rad/s, hover thrust {controller.hover_thrust:g} N, J = '
            f'{_vec(sim.inertia)} kg m$^2$')


def _section(allocator, thrust, plane):
    """Return the boundary (N m) of the polytope's section by a plane of two axes."""
    a, b = plane
    points = []
    for angle in np.linspace(0.0, 2.0 * math.pi, POLYTOPE_DIRECTIONS, endpoint=False):
        d = [0.0, 0.0, 0.0]
        d[a], d[b] = math.cos(angle), math.sin(angle)
        reach = allocator.reach(tuple(d), thrust)
        points.append((reach * d[a], reach * d[b]))
    return np.array(points)


def authority(setup):
    """
    Draw the torque polytope of the mixer and the motors' limits against the seed's box.

    At the hover thrust (and at 1.5 times it), the torques the vehicle's rotors can give
    (every w_i in [w_min, w_max], the collective thrust held): its sections by the
    roll-pitch, roll-yaw and pitch-yaw planes, against the seed's +-max_torque box; the
    single-axis authority, which of the box's corners the rotors reach; and the figure of
    the rotors' numbering.
    """
    from ...control.allocation import Allocator
    sim, controller = rotor_params(setup)
    allocator = Allocator.of(sim)
    hover = controller.hover_thrust
    box = sim.max_torque
    axes = ('x', 'y', 'z')
    result = Result('authority', f'the torque polytope of {sim.rotor_geometry} rotors at '
                    f'hover thrust {hover:g} N against the +-max_torque box {_vec(box)} N m')
    single = {}
    for i, name in enumerate(axes):
        unit = [0.0, 0.0, 0.0]
        unit[i] = 1.0
        plus = allocator.reach(tuple(unit), hover)
        minus = allocator.reach(tuple(-u for u in unit), hover)
        single[name] = (plus, minus)
        result.summary.append(
            f'tau_{name}: +{plus:.4g} / -{minus:.4g} N m at hover (the box: +-{box[i]:g}, '
            f'{"inside" if min(plus, minus) >= box[i] else "beyond"} the rotors)')
    corners = 0
    for sx in (1.0, -1.0):
        for sy in (1.0, -1.0):
            for sz in (1.0, -1.0):
                corner = (sx * box[0], sy * box[1], sz * box[2])
                corners += allocator.reach(corner, hover) >= 1.0
    result.summary.append(f"{corners} of the box's 8 corners are inside the polytope at hover")
    for factor in POLYTOPE_THRUSTS[1:]:
        roll = allocator.reach((1.0, 0.0, 0.0), factor * hover)
        if roll > 0.0:
            yaw = allocator.reach((0.0, 0.0, 1.0), factor * hover)
            result.summary.append(
                f'at {factor:g} x hover thrust: tau_x +-{roll:.4g}, tau_z +-{yaw:.4g} N m '
                '(the collective thrust sets the headroom)')
    result.numbers = {'single_axis': single, 'box_corners_inside': corners}
    line = _rotor_line(sim, controller)
    g = sim.rotor_model.geometry
    result.figures.append(figures.rotor_layout(
        _out(setup, 'rotors_numbering.png'), g.positions, g.spins,
        f'Rotor numbering ({sim.rotor_geometry}, PX4 order), seen from above', line))
    planes = ((0, 1), (0, 2), (1, 2))
    styles = ({'color': 'tab:blue'}, {'color': 'tab:orange', 'linestyle': ':'})
    sections = []
    columns = [('plane', []), ('thrust [N]', []), ('tau_a [N m]', []), ('tau_b [N m]', [])]
    for a, b in planes:
        curves = []
        for factor, style in zip(POLYTOPE_THRUSTS, styles):
            points = _section(allocator, factor * hover, (a, b))
            curves.append((f'rotors at {factor:g} x hover thrust', points[:, 0], points[:, 1],
                           style))
            for x, y in points:
                for (_, column), value in zip(columns, (f'{axes[a]}{axes[b]}', factor * hover,
                                                        x, y)):
                    column.append(value)
        sections.append((f'$\\tau_{axes[a]}$ (N m)', f'$\\tau_{axes[b]}$ (N m)', curves))
    result.figures.append(figures.polytope_sections(
        _out(setup, 'authority_polytope.png'), sections,
        [(box[a], box[b]) for a, b in planes],
        "Torque authority: the rotors' polytope against the seed's box "
        '(sections by the planes of two axes, the third torque zero)', line))
    path = _out(setup, 'authority_polytope.csv')
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow([name for name, _ in columns])
        writer.writerows(zip(*(values for _, values in columns)))
    result.csv.append(path)
    return result


def _tilt(orientation):
    """Return the angle (rad) between body z and world z of quaternions (n, 4): roll, pitch."""
    q = np.asarray(orientation)
    return np.arccos(np.clip(1.0 - 2.0 * (q[:, 0] ** 2 + q[:, 1] ** 2), -1.0, 1.0))


def motor_saturation(setup):
    """
    Run the default controller's 30 degree steps with the rotors in the loop, and the box.

    The closed-loop study's steps on the vehicle of :func:`rotor_params`: once through
    the rotors (the allocation and its desaturation, the rotor lag), once in torque mode
    (the seed's box). Prints the step figures of both and how long the rotors were at
    their limits.
    """
    sim, controller = rotor_params(setup)
    duration = setup.duration or DURATIONS['motor-saturation']
    n = _steps(duration, sim.step_size)
    setpoint = closed_loop_setpoint()
    motors = run_closed_loop(sim, controller, n, attitude_setpoint=setpoint)
    box = run_closed_loop(sim.with_changes(actuation='torque'),
                          controller.with_changes(output='torque'), n,
                          attitude_setpoint=setpoint)
    t = motors.time
    result = Result('motor-saturation', f'{setpoint.describe()} with the rotors in the loop '
                    f'against the torque box, {duration:g} s')
    euler = {name: quaternion.to_euler_array(run.orientation)
             for name, run in (('motors', motors), ('box', box))}
    for name, run in (('rotors', motors), ('torque box', box)):
        rows = step_metrics(t, euler['motors' if run is motors else 'box'], run.saturated,
                            STEP_ANGLE)
        result.summary += [f'{name}: {_metric_text(row)}' for row in rows]
        result.numbers[name] = rows
    h = sim.step_size
    at_limit = ((motors.motor_commands <= sim.rotor_min_speed)
                | (motors.motor_commands >= sim.rotor_max_speed)).any(axis=1)
    cut = motors.saturated.any(axis=1)
    result.summary.append(f'a rotor at its speed limit for {at_limit.sum() * h:.3f} s, the '
                          f'allocation cut the torque for {cut.sum() * h:.3f} s; largest yaw '
                          f'demand {np.abs(motors.torque_cmd[:, 2]).max():.4g} N m, given '
                          f'{np.abs(motors.applied_torque[:, 2]).max():.4g} N m')
    line = _loop_line(sim, controller) + '\n' + _rotor_line(sim, controller)
    result.figures.append(figures.line_plot(
        _out(setup, 'motor_saturation_attitude.png'),
        [{'x': t, 'y': np.degrees(euler['motors'][:, i]), 'label': f'{figures.EULER[i]}, rotors',
          'color': figures.AXIS_COLOURS[i]} for i in range(3)]
        + [{'x': t, 'y': np.degrees(euler['box'][:, i]), 'label': f'{figures.EULER[i]}, box',
            'color': figures.AXIS_COLOURS[i], 'linestyle': ':'} for i in range(3)],
        ('Time (s)', 'Euler angle (deg)', 'Step response with the rotors in the loop (solid) '
         'and with the torque box (dotted)'), line, legend_loc='below'))
    result.figures.append(figures.line_plot(
        _out(setup, 'motor_saturation_torque.png'),
        [{'x': t, 'y': motors.torque_cmd[:, i], 'label': f'$\\tau_{a}$ demanded',
          'color': figures.AXIS_COLOURS[i], 'linestyle': ':', 'drawstyle': 'steps-post'}
         for i, a in enumerate(figures.AXES)]
        + [{'x': t, 'y': motors.applied_torque[:, i], 'label': f'$\\tau_{a}$ allocated',
            'color': figures.AXIS_COLOURS[i], 'drawstyle': 'steps-post'}
           for i, a in enumerate(figures.AXES)],
        ('Time (s)', 'Torque (N m)', "The controller's torque and what the allocation gives "
         '(desaturation: yaw first)'), line, legend_loc='below'))
    result.figures.append(figures.line_plot(
        _out(setup, 'motor_saturation_speeds.png'),
        [{'x': t, 'y': motors.rotor_speeds[:, i], 'label': f'rotor {i + 1}'} for i in range(4)]
        + [{'x': [t[0], t[-1]], 'y': [v, v], 'label': label, 'color': 'grey',
            'linestyle': ':'} for v, label in ((sim.rotor_max_speed, 'speed limits'),
                                               (sim.rotor_min_speed, '_nolegend_'))],
        ('Time (s)', 'Rotor speed (rad/s)', 'Rotor speeds during the steps'), line,
        legend_loc='below'))
    result.csv.append(_write_csv(_out(setup, 'motor_saturation.csv'), [
        ('t [s]', t),
        *[(f'{n}_rotors [rad]', euler['motors'][:, i]) for i, n in enumerate(figures.EULER)],
        *[(f'{n}_box [rad]', euler['box'][:, i]) for i, n in enumerate(figures.EULER)],
        *[(f'torque_cmd_{a} [N m]', motors.torque_cmd[:, i]) for i, a in enumerate(figures.AXES)],
        *[(f'allocated_{a} [N m]', motors.applied_torque[:, i])
          for i, a in enumerate(figures.AXES)],
        *[(f'rotor_{i + 1} [rad/s]', motors.rotor_speeds[:, i]) for i in range(4)]]))
    return result


def _level_with_a_lost_motor(sim, thrust, lost):
    """
    Return (speeds, yaw torque) holding roll and pitch torque zero without rotor lost.

    speeds: the 4 speeds (rad/s, lost's 0) that give thrust (N) with zero roll and pitch
    torque; the yaw torque (N m) they leave. None when no such speeds exist.
    """
    model = sim.rotor_model.nominal
    keep = [i for i in range(4) if i != lost]
    rows = np.array([model[0], model[1], model[2]])[:, keep]
    u = np.linalg.solve(rows, [thrust, 0.0, 0.0])
    if np.any(u < 0.0):
        return None
    full = np.zeros(4)
    full[keep] = u
    return np.sqrt(full), float(np.dot(model[3], full))


def faults(setup):
    """
    Hold level with one motor at 50 % and with it lost: a quad cannot hold yaw then.

    The default controller (fault-unaware: it allocates to 4 healthy rotors) holding
    level from hover, rotor FAULT_MOTOR's efficiency dropping at FAULT_TIME s to 0.5
    and to 0.0. With a rotor lost, holding zero roll and pitch torque at the hover
    thrust fixes the 3 other rotors' speeds, and their drag leaves a yaw torque that
    no rotor is left to cancel: the plant held at those speeds (roll and pitch exactly
    level) spins up in yaw until the rate clamp.
    """
    sim, controller = rotor_params(setup)
    duration = setup.duration or DURATIONS['faults']
    h = sim.step_size
    n = _steps(duration, h)
    # At FAULT_TIME, or a third into a shorter run.
    fault_time = min(FAULT_TIME, round(duration / 3.0 / h) * h)
    runs = {}
    make = _maker(setup) or (lambda sim, controller: None)
    flown = {}
    for label, efficiency in (('healthy', 1.0), (f'motor {FAULT_MOTOR} at 50 %',
                                                 FAULT_EFFICIENCY),
                              (f'motor {FAULT_MOTOR} lost', 0.0)):
        schedule = profiles.FaultSchedule.from_dict({'motor_efficiency': {
            'times': [fault_time], 'motors': [FAULT_MOTOR], 'values': [efficiency]}})
        flown[label] = make(sim, controller)
        runs[label] = run_closed_loop(sim, controller, n, faults=schedule,
                                      controller=flown[label])
    t = runs['healthy'].time
    result = Result('faults', f'holding level; from t = {fault_time:g} s motor {FAULT_MOTOR} '
                    f'at {100 * FAULT_EFFICIENCY:g} % or lost; {duration:g} s')
    if setup.flown is not None:
        result.summary.append(_flown_line(setup) + '; its torque is allocated to the rotors '
                              "by the controller's allocator")
    after = t >= fault_time
    for label, run in runs.items():
        tilt = np.degrees(_tilt(run.orientation))
        late = t >= duration - min(1.0, duration - fault_time)
        over = np.nonzero(after & (tilt > 30.0))[0]
        result.summary.append(
            f'{label}: peak tilt {tilt[after].max():.3f} deg, {tilt[late].max():.3f} deg in '
            f'the last second; yaw rate at the end {run.angular_velocity[-1, 2]:+.3f} rad/s; '
            f'thrust {run.thrust[-1]:.4g} N (hover {controller.hover_thrust:g} N)'
            + (f'; tilt past 30 deg {t[over[0]] - fault_time:.3f} s after the fault'
               if len(over) else ''))
        result.numbers[label] = {'peak_tilt_deg': float(tilt[after].max()),
                                 'final_tilt_deg': float(tilt[late].max())}
    result.summary += _failed_lines(setup, flown)
    held = _level_with_a_lost_motor(sim, controller.hover_thrust, FAULT_MOTOR - 1)
    line = _loop_line(sim, controller) + '\n' + _rotor_line(sim, controller)
    if setup.flown is not None:
        line += f'; {setup.flown.kind} controller {setup.flown.target}'
    lost_label = f'motor {FAULT_MOTOR} lost'
    series = [{'x': t, 'y': runs[lost_label].angular_velocity[:, 2],
               'label': 'closed loop (allocating to 4 rotors)', 'color': 'tab:red'}]
    if held is not None:
        speeds, yaw = held
        level = sim.with_changes(motor_efficiency=[0.0 if i == FAULT_MOTOR - 1 else 1.0
                                                   for i in range(4)],
                                 initial_rotor_speeds=list(speeds), command_timeout=0.0)
        plant = Simulator(level)
        plant.command_motors(speeds)
        steps = [plant.step() for _ in range(n - round(fault_time / h))]
        yaw_rate = np.array([0.0] + [r.angular_velocity[2] for r in steps])
        tilt_held = max([math.degrees(_tilt(np.array([r.orientation]))[0]) for r in steps]
                        + [0.0])
        clamp = sim.max_angular_velocity[2]
        result.summary.append(
            f'{lost_label}, roll and pitch held at zero torque with the 3 others: the speeds '
            f'{_vec(np.round(speeds, 2))} rad/s leave tau_z = {yaw:+.4g} N m, '
            f'{yaw / sim.inertia[2]:+.4g} rad/s^2 of yaw: the body spins up to the '
            f'{clamp:g} rad/s rate clamp in {clamp / abs(yaw / sim.inertia[2]):.3f} s '
            f'(largest tilt {tilt_held:.2e} deg). A quad cannot hold yaw with a lost motor.')
        result.numbers['lost_motor_yaw_torque'] = yaw
        series.append({'x': np.arange(len(yaw_rate)) * h + fault_time, 'y': yaw_rate,
                       'label': 'roll and pitch held level (3 rotors at fixed speeds)',
                       'color': 'tab:purple', 'linestyle': '--'})
    else:
        result.summary.append(f'{lost_label}: no speeds of the 3 others hold roll and pitch at '
                              'the hover thrust')
    result.figures.append(figures.line_plot(
        _out(setup, 'faults_level.png'),
        [{'x': t, 'y': np.degrees(_tilt(run.orientation)), 'label': label}
         for label, run in runs.items()],
        ('Time (s)', 'Tilt from level (deg)', 'Holding level with a weak and a lost motor'),
        line, shade=(fault_time, t[-1], 'fault'), legend_loc='center right'))
    result.figures.append(figures.line_plot(
        _out(setup, 'faults_lost_motor_yaw.png'), series,
        ('Time (s)', 'Yaw rate (rad/s)',
         f'A quad cannot hold yaw with a lost motor (motor {FAULT_MOTOR} at t = '
         f'{fault_time:g} s)'), line, legend_loc='best'))
    result.figures.append(figures.line_plot(
        _out(setup, 'faults_speeds.png'),
        [{'x': t, 'y': runs[f'motor {FAULT_MOTOR} at 50 %'].rotor_speeds[:, i],
          'label': f'rotor {i + 1}'} for i in range(4)],
        ('Time (s)', 'Rotor speed (rad/s)', f'Rotor speeds, motor {FAULT_MOTOR} at 50 % from '
         f't = {fault_time:g} s: the controller raises it (its integral)'), line,
        legend_loc='below'))
    result.csv.append(_write_csv(_out(setup, 'faults.csv'), [
        ('t [s]', t), *[(f'tilt_{i} [rad]', _tilt(run.orientation))
                        for i, run in enumerate(runs.values())],
        *[(f'yaw_rate_{i} [rad/s]', run.angular_velocity[:, 2])
          for i, run in enumerate(runs.values())]]))
    return result
