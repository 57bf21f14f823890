"""The faults of a simulator node on diagnostics, and their reset to healthy (~/reset)."""

from ..sim import profiles

__all__ = ['active_faults', 'clear_faults', 'fault_values']

_NS = 1_000_000_000


def active_faults(p, simulator):
    """Return the names of the faults active now (a node's diagnostics message)."""
    found = []
    if p.motor_fault:
        found.append('motor efficiency ' + ', '.join(
            f'{i + 1}: {e:g}' for i, e in enumerate(p.motor_efficiency) if e != 1.0))
    if p.gyro_stuck_axes:
        found.append(f'gyro stuck on {p.gyro_stuck_axes}')
    until = simulator.dropout_until_ns if simulator is not None else None
    if until is not None and simulator.time_ns < until:
        found.append('imu dropout')
    return found


def fault_values(p, simulator):
    """Return the diagnostics values of the actuation, the rotors and the faults."""
    values = {(name if name.startswith('fault') else f'model: {name}'): text
              for name, text in p.actuation_models().items()}
    until = simulator.dropout_until_ns
    values['fault: imu dropout'] = ('none' if until is None or simulator.time_ns >= until
                                    else f'until t = {until / _NS} s')
    if p.motors:
        values['rotor speeds (rad/s)'] = [f'{w:.6g}' for w in simulator.rotor_speeds]
        values['collective thrust (N)'] = f'{simulator.current_result().thrust:.6g}'
    return values


def clear_faults(node, p):
    """
    Set node's fault parameters back to healthy (~/reset); return the names changed.

    Through the node's own parameter set, so that the parameters, the simulator and any
    parameter client agree.
    """
    from rclpy.parameter import Parameter
    changes = [Parameter(name, value=list(healthy) if isinstance(healthy, tuple) else healthy)
               for name, healthy in profiles.FAULTS.items()
               if hasattr(p, name) and getattr(p, name) != healthy]
    if changes:
        node.set_parameters(changes)
    return [c.name for c in changes]
