"""
The rules of a plant step around the RK4 step, one body at a time, free of ROS and numba.

One plant step is: the command saturated to max_torque (:func:`saturate`), the RK4 step
and the rate clamp (:func:`advance`: :func:`.rigid_body.step_body`, :func:`clamp_rates`),
the quaternion renormalised (:func:`.quaternion.normalize`), the outputs at the new
state (:func:`outputs`), and the divergence hold: a step whose state is not finite
(:func:`is_finite_state`) is not taken, the body keeps its last finite state until reset.
:class:`.simulator.Simulator` takes them in one call of :func:`step`; the batch kernels of
:mod:`.batch` and :mod:`..envs.task` compile them, so N bodies in a batch follow the same
rules, bit for bit.

With the rotors (actuation motors) the command is 4 rotor speeds clamped to the motors'
speed range (:func:`clamp_speeds`) and each rotor's time constant of the step is picked
from the direction it must go (:func:`rotor_time_constants`); the rotors' torque takes
the place of the saturated command.

Units: N m, rad/s, rad/s^2, J, N. Vectors are 3 floats in the body frame; rotor values
are 4 floats, rotors 1 to 4.
"""

import math

from ..physics import quaternion, rigid_body
from ..physics.limits import clip

__all__ = ['advance', 'clamp_rates', 'clamp_speeds', 'finite_sum', 'is_finite_state', 'outputs',
           'rotor_thrust', 'rotor_time_constants', 'saturate', 'step']


def saturate(command, limit):
    """
    Return (applied, saturated): command (N m) limited per axis to +-limit (N m).

    saturated is True when some axis was cut (a NaN command counts as cut).
    """
    cx, cy, cz = command
    lx, ly, lz = limit
    ax, ay, az = clip(cx, lx), clip(cy, ly), clip(cz, lz)
    return (ax, ay, az), (ax != cx) or (ay != cy) or (az != cz)


def clamp_rates(free, limit):
    """
    Return (omega, clamped): the rates free (rad/s) limited per axis to +-limit (rad/s).

    clamped is True when the clamp changed some axis; a NaN rate stays NaN.
    """
    fx, fy, fz = free
    lx, ly, lz = limit
    if -lx <= fx <= lx and -ly <= fy <= ly and -lz <= fz <= lz:
        # Inside the limits clip gives every value back (a NaN fails and is clipped).
        return free, False
    wx, wy, wz = clip(fx, lx), clip(fy, ly), clip(fz, lz)
    return (wx, wy, wz), (wx != fx) or (wy != fy) or (wz != fz)


def advance(omega, q, torques, body, tensor, lag, rotors):
    """
    Take the RK4 step and the rate clamp of one body; return the new state and torques.

    torques: (applied, total), the saturated command (N m) and applied plus the
    disturbance (N m), the torque on the body without the lag or the rotors. body: (h,
    inertia, limit), the step (s), the principal inertia (as in
    :func:`.rigid_body.step_body`) and the rate clamp (rad/s). tensor, lag, rotors: as in
    :func:`.rigid_body.step_body`, each None when off (with the lag, the command is
    applied and lag carries tau_a, T and the disturbance; with the rotors, the rotors
    give the torque). Returns (omega, clamped, q, lag, rotors, control, acting):
    the clamped omega (rad/s), whether the clamp acted, q not yet normalised (None
    without attitude), lag and rotors advanced (None when off), the control torque at
    the end of the step (tau_a, the rotors' torque at the new state, or applied; N m)
    and the torque acting then (control plus the disturbance, or total; N m).
    """
    applied, total = torques
    h, inertia, limit = body
    torque = total if lag is None else applied
    free, new_q, new_lag, new_rotors = rigid_body.step_body(omega, q, (torque, torque, torque),
                                                            h, inertia, tensor, lag, rotors)
    new_omega, clamped = clamp_rates(free, limit)
    if rotors is not None:
        speeds, _, _, mixer, gyroscopic, d = new_rotors
        wx, wy, wz = new_omega
        control = rigid_body.rotor_torque(wx, wy, wz, speeds, mixer, gyroscopic)
        acting = (control[0] + d[0], control[1] + d[1], control[2] + d[2])
    elif lag is None:
        control, acting = applied, total
    else:
        control = (new_lag[0], new_lag[1], new_lag[2])
        acting = (new_lag[0] + lag[4], new_lag[1] + lag[5], new_lag[2] + lag[6])
    return new_omega, clamped, new_q, new_lag, new_rotors, control, acting


def step(omega, q, torques, body, tensor, lag, rotors):
    """
    Take one plant step of one body: advance, renormalise, outputs, and whether it is finite.

    The arguments of :func:`advance`, q a unit quaternion. Returns (finite, omega,
    clamped, q, lag, rotors, control, acceleration, energy): finite False when some
    value of the new state is not finite (:func:`is_finite_state`; the caller then holds
    its last finite state), the new omega (rad/s) clamped and whether the clamp acted,
    q renormalised, lag and rotors advanced (None when off), the control torque (N m)
    and the outputs at the new state under the torque acting then (rad/s^2, J).
    """
    new_omega, clamped, new_q, new_lag, new_rotors, control, acting = advance(
        omega, q, torques, body, tensor, lag, rotors)
    unit = quaternion.normalize(*new_q)
    acceleration, energy = outputs(new_omega, acting, body[1], tensor)
    torque = None if lag is None else control
    # The sum's test settles nearly every step at the cost of one call.
    finite = (finite_sum(new_omega, unit, acceleration, energy, torque)
              or is_finite_state(new_omega, unit, acceleration, energy, torque))
    return finite, new_omega, clamped, unit, new_lag, new_rotors, control, acceleration, energy


def outputs(omega, torque, inertia, tensor):
    """
    Return (angular acceleration (rad/s^2), kinetic energy (J)) of state omega under torque.

    inertia and tensor as in :func:`.rigid_body.step_body`: principal axes, or the full
    tensor's fields (tensor not None).
    """
    wx, wy, wz = omega
    tx, ty, tz = torque
    return (rigid_body.euler_rates(wx, wy, wz, tx, ty, tz, inertia, tensor),
            rigid_body.energy(wx, wy, wz, inertia, tensor))


def finite_sum(omega, q, acceleration, energy, lag):
    """
    Return True when the sum of a step's values is finite: then every value is finite.

    The arguments of :func:`is_finite_state`. NaN and inf carry through a sum, so True
    settles it; False may still be a finite state whose sum overflowed. Free of
    branches, so a compiled loop over N vehicles that takes it vectorises (the vehicles
    it fails are then taken one by one with :func:`is_finite_state`).
    """
    total = (energy + acceleration[0] + acceleration[1] + acceleration[2] + omega[0]
             + omega[1] + omega[2] + q[0] + q[1] + q[2] + q[3])
    if lag is not None:
        total += lag[0] + lag[1] + lag[2]
    return math.isfinite(total)


def is_finite_state(omega, q, acceleration, energy, lag):
    """
    Return True when every value of a step's state is finite.

    omega, acceleration: 3 floats; q: 4 floats; energy: a float; lag: the applied
    torque (3 floats), or None. A finite sum (:func:`finite_sum`) settles it at once; a
    sum that overflowed, or a non-finite value, is looked at value by value.
    """
    if finite_sum(omega, q, acceleration, energy, lag):
        return True
    wx, wy, wz = omega
    qx, qy, qz, qw = q
    ax, ay, az = acceleration
    values_finite = (math.isfinite(energy) and math.isfinite(ax) and math.isfinite(ay)
                     and math.isfinite(az) and math.isfinite(wx) and math.isfinite(wy)
                     and math.isfinite(wz) and math.isfinite(qx) and math.isfinite(qy)
                     and math.isfinite(qz) and math.isfinite(qw))
    if lag is not None:
        values_finite = (values_finite and math.isfinite(lag[0]) and math.isfinite(lag[1])
                         and math.isfinite(lag[2]))
    return values_finite


def clamp_speeds(commands, low, high):
    """
    Return (clamped, saturated): 4 rotor speed commands (rad/s) limited to [low, high].

    saturated is True when some command was cut (comparisons only; the caller refuses
    NaN and negative commands).
    """
    c1, c2, c3, c4 = commands
    k1 = low if c1 < low else high if c1 > high else c1
    k2 = low if c2 < low else high if c2 > high else c2
    k3 = low if c3 < low else high if c3 > high else c3
    k4 = low if c4 < low else high if c4 > high else c4
    return (k1, k2, k3, k4), (k1 != c1) or (k2 != c2) or (k3 != c3) or (k4 != c4)


def rotor_time_constants(speeds, commands, up, down):
    """
    Return each rotor's time constant (s) for the step: up while w_c > w, otherwise down.

    Picked once per step from sign(w_c - w) at the step's start, as Gazebo's
    FirstOrderFilter does (up and down are its timeConstantUp and timeConstantDown).
    """
    w1, w2, w3, w4 = speeds
    c1, c2, c3, c4 = commands
    return (up if c1 > w1 else down, up if c2 > w2 else down, up if c3 > w3 else down,
            up if c4 > w4 else down)


def rotor_thrust(speeds, thrust):
    """Return the collective thrust sum_i e_i k_f w_i^2 (N) of speeds w (rad/s)."""
    w1, w2, w3, w4 = speeds
    return thrust[0] * w1 * w1 + thrust[1] * w2 * w2 + thrust[2] * w3 * w3 + thrust[3] * w4 * w4
