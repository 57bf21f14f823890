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
