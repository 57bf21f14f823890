r"""
The mixer of four rotors: geometry, numbering, and the map from rotor speeds to torque.

Free of ROS and numba; plain Python, made once per parameter set (never in a step).

Body frame FLU (REP 103: x forward, y left, z up); a rotor's spin is seen from above,
s_i = +1 for counter-clockwise (CCW), -1 for clockwise (CW). Rotor i at (x_i, y_i) m
turning at w_i rad/s gives the thrust T_i = e_i k_f w_i^2 (N, along +z) and the torque

    tau_i = (y_i T_i, -x_i T_i, -s_i e_i k_m w_i^2)   (N m)

(r x T z, and the reaction of the drag torque that spins the rotor), with k_f the thrust
coefficient (N/(rad/s)^2), k_m the drag coefficient (N m/(rad/s)^2) and e_i in [0, 1]
the motor's efficiency (1 healthy, 0 a lost motor). So tau = B (w^2) with the rows of
:func:`torque_rows`, b_i = (y_i k_f e_i, -x_i k_f e_i, -s_i k_m e_i), which are the
``mixer`` argument of :func:`..physics.rigid_body.step_body`.

Numbering (PX4's, in FLU; seen from above, front up)::

         Quad X                      Quad +
                                      front
    3 CW         1 CCW                3 CW
        \     /                          |
         \   /              x       2 CCW --+-- 1 CCW
          [ ]               ^              |
         /   \              |              |
        /     \        y <--+             4 CW
    2 CCW        4 CW                     rear

* ``quad_x``: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW, at
  (+-L/sqrt(2), +-L/sqrt(2)); PX4's ``quad_x`` (its FRD positions with y negated).
* ``quad_plus``: 1 right CCW, 2 left CCW, 3 front CW, 4 rear CW, at distance L.
* ``general``: arm angles a_i (deg, from +x towards +y, counter-clockwise seen from
  above), arm lengths L_i (m) and spins; rotor i at (L_i cos a_i, L_i sin a_i).

Another tool's numbering is remapped onto this one, e.g. RotorPy's (r1 front-left CW,
r2 front-right CCW, r3 rear-right CW, r4 rear-left CCW) is rotors (3, 1, 4, 2) here.
"""

import math
from typing import NamedTuple

__all__ = ['GEOMETRIES', 'ROTORS', 'ROTOR_NAMES', 'SPINS', 'Geometry', 'RotorModel',
           'geometry', 'gyroscopic_row', 'rank_problem', 'rotor_model', 'thrust_row',
           'torque_rows']

ROTORS = 4
ROTOR_NAMES = ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')
GEOMETRIES = ('quad_x', 'quad_plus', 'general')
SPINS = {'ccw': 1.0, 'cw': -1.0}
# PX4's numbering: (arm angle in deg from +x towards +y, spin) of rotors 1..4.
QUAD_X = ((-45.0, 'ccw'), (135.0, 'ccw'), (45.0, 'cw'), (-135.0, 'cw'))
QUAD_PLUS = ((-90.0, 'ccw'), (90.0, 'ccw'), (0.0, 'cw'), (180.0, 'cw'))
AXES = ('roll (torque about x)', 'pitch (torque about y)', 'yaw (torque about z)')
# A singular value below this, relative to the largest, is a rank deficiency.
RANK_TOLERANCE = 1e-9


class Geometry(NamedTuple):
    """Where the 4 rotors are (m, body frame) and how they spin (+1 CCW, -1 CW)."""

    name: str
    positions: tuple    # 4 (x, y) in m
    spins: tuple        # 4 floats, +1.0 CCW, -1.0 CW


def geometry(name, arm_length=None, angles=None, lengths=None, spins=None):
    """
    Return the :class:`Geometry` of name ('quad_x', 'quad_plus' or 'general').

    quad_x and quad_plus take arm_length L (m, centre to rotor axis); general takes
    angles (4, deg), lengths (4, m) and spins (4 of 'ccw' / 'cw'). Raises ValueError
    for an unknown name.
    """
    if name == 'quad_x':
        # Exactly symmetric, so equal speeds cancel in roll and pitch to the bit.
        d = arm_length * math.sqrt(0.5)
        positions = ((d, -d), (-d, d), (d, d), (-d, -d))
        spin_names = [s for _, s in QUAD_X]
    elif name == 'quad_plus':
        a = arm_length
        positions = ((0.0, -a), (0.0, a), (a, 0.0), (-a, 0.0))
        spin_names = [s for _, s in QUAD_PLUS]
    elif name == 'general':
        positions = tuple((r * math.cos(math.radians(t)), r * math.sin(math.radians(t)))
                          for t, r in zip(angles, lengths))
        spin_names = list(spins)
    else:
        raise ValueError(f'unknown rotor geometry {name!r}; known: {", ".join(GEOMETRIES)}')
    return Geometry(name, positions, tuple(SPINS[s] for s in spin_names))


def torque_rows(geometry, thrust_coefficient, drag_coefficient, efficiency=(1.0,) * ROTORS):
    """
    Return the mixer (b_x, b_y, b_z), 4 coefficients each (N m s^2): tau = B (w^2).

    b_x,i = y_i k_f e_i, b_y,i = -x_i k_f e_i, b_z,i = -s_i k_m e_i.
    """
    kf, km = thrust_coefficient, drag_coefficient
    gains = [kf * e for e in efficiency]
    bx = tuple(y * g for (_, y), g in zip(geometry.positions, gains))
    by = tuple(-x * g for (x, _), g in zip(geometry.positions, gains))
    bz = tuple(-s * (km * e) for s, e in zip(geometry.spins, efficiency))
    return bx, by, bz


def thrust_row(thrust_coefficient, efficiency=(1.0,) * ROTORS):
    """Return each rotor's thrust per w^2, e_i k_f (N s^2): the collective thrust row."""
    return tuple(thrust_coefficient * e for e in efficiency)


def gyroscopic_row(geometry, rotor_inertia):
    """Return J_r s_i per rotor (kg m^2), the ``gyroscopic`` argument of step_body."""
    return tuple(rotor_inertia * s for s in geometry.spins)


class RotorModel(NamedTuple):
    """The rotors' arguments of the plant step, made once per parameter set."""

    geometry: Geometry
    mixer: tuple        # (b_x, b_y, b_z), 4 each, N m s^2, with the efficiencies
    thrust: tuple       # e_i k_f per rotor, N s^2
    gyroscopic: tuple   # J_r s_i per rotor, kg m^2
    nominal: tuple      # (thrust row, b_x, b_y, b_z) of healthy motors: the allocation's map


def rotor_model(geometry, thrust_coefficient, drag_coefficient, rotor_inertia=0.0,
                efficiency=(1.0,) * ROTORS):
    """Return the :class:`RotorModel` of a geometry and its coefficients (SI units)."""
    return RotorModel(
        geometry, torque_rows(geometry, thrust_coefficient, drag_coefficient, efficiency),
        thrust_row(thrust_coefficient, efficiency), gyroscopic_row(geometry, rotor_inertia),
        (thrust_row(thrust_coefficient),) + torque_rows(geometry, thrust_coefficient,
                                                        drag_coefficient))


def rank_problem(geometry, thrust_coefficient, drag_coefficient):
    """
    Return why the healthy rotors cannot set every torque and the thrust apart, or None.

    The map (T, tau) = A (w^2), A = [k_f (1, 1, 1, 1); B], must have full rank 4 for
    the rotors to control roll, pitch and yaw at any collective thrust, and for the
    allocation to invert it. The text names the axis that cannot be controlled: one
    whose row of B is zero, or the combination of rows that depends on the others.
    """
    import numpy as np
    rows = np.array((thrust_row(thrust_coefficient),)
                    + torque_rows(geometry, thrust_coefficient, drag_coefficient))
    scale = np.abs(rows).max()
    if not np.isfinite(scale) or scale == 0.0:
        return 'the rotors give neither thrust nor torque'
    norms = np.linalg.norm(rows, axis=1)
    for axis, norm in enumerate(norms[1:]):
        if norm <= RANK_TOLERANCE * norms.max():
            return f'no rotor gives {AXES[axis]}: it cannot be controlled'
    unit = rows / norms[:, None]
    left, values, _ = np.linalg.svd(unit)
    if values[-1] > RANK_TOLERANCE * values[0]:
        return None
    # The dependent combination of rows: v with v^T A = 0, A's left singular vector.
    null = left[:, -1]
    involved = [k for k in range(4) if abs(null[k]) > 1e-6]
    torques = [AXES[k - 1] for k in involved if k > 0]
    if 0 in involved and len(torques) == 1:
        return (f'{torques[0]} cannot be set apart from the collective thrust: it cannot be '
                'controlled at a given thrust')
    if not torques:
        return 'the rotors give no collective thrust'
    return f'{" and ".join(torques)} depend on each other: they cannot be controlled apart'
