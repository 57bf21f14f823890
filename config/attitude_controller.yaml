# attitude_controller parameters: the defaults, tuned for the study's vehicle (SI units).
# J = (0.002, 0.002, 0.004) kg m^2, max torque 0.1 N m, h = 0.0125 s; see docs/closed_loop.md.
/**/attitude_controller:       # any namespace, so the pair runs in /uav1 alike
  ros__parameters:
    mode: attitude                                  # attitude (attitude_setpoint) or rate (rate_setpoint)
    attitude_gain: [10.0, 10.0, 5.0]                # 1/s, rate setpoint per rad of attitude error
    rate_gain: [0.07, 0.07, 0.14]                   # N m s/rad
    rate_integral_gain: [0.28, 0.28, 0.56]          # N m/rad
    rate_derivative_gain: [0.0002, 0.0002, 0.0004]  # N m s^2/rad, on the measured rate
    integral_limit: [0.05, 0.05, 0.05]              # N m, bound of the integral term
    max_rate_setpoint: [5.0, 5.0, 2.5]              # rad/s
    max_torque: [0.1, 0.1, 0.1]                     # N m, per-axis saturation
    inertia: [0.002, 0.002, 0.004]                  # kg m^2, for the feed-forward
    feed_forward: true                              # add omega x (J omega)
    anti_windup: true                               # no integration while saturating
    initial_attitude_setpoint: [0.0, 0.0, 0.0, 1.0]  # [x, y, z, w], level (read-only)
    initial_rate_setpoint: [0.0, 0.0, 0.0]          # rad/s, rate mode (read-only)
    max_update_interval: 0.5                        # s; a longer stamp gap restarts the time base
    frame_id: base_link                             # body frame of torque_cmd
    # Motor commands (docs/rotors.md): torque here; with output motors the torque and the
    # hover thrust are allocated to the rotors below (the seed body's, config/vehicles/).
    output: torque                                  # torque (torque_cmd) or motors (motor_cmd; read-only)
    hover_thrust: 4.903325                          # N, m g the allocation asks for
    rotor_geometry: quad_x                          # the allocation's mixer (PX4 numbering, FLU)
    rotor_arm_length: 0.125                         # m
    rotor_arm_angles: [-45.0, 135.0, 45.0, -135.0]  # deg (general)
    rotor_arm_lengths: [0.125, 0.125, 0.125, 0.125]  # m (general)
    rotor_spins: [ccw, ccw, cw, cw]                 # (general)
    thrust_coefficient: 2.4516625e-06               # N/(rad/s)^2
    drag_coefficient: 3.92266e-08                   # N m/(rad/s)^2
    rotor_min_speed: 0.0                            # rad/s
    rotor_max_speed: 1000.0                         # rad/s
