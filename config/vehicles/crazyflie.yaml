# Bitcraze Crazyflie 2.x (quad X, 92 mm motor to motor).
# [F15] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#       BA thesis, ETH Zurich, 2015: mass, inertia tensor, arm.
# [RP]  RotorPy, rotorpy/vehicles/crazyflie_params.py (github.com/spencerfolk/rotorpy,
#       commit 9b760b8): rotor coefficients, speed range, motor time constant (which it
#       takes from Eschmann et al., "Data-Driven System Identification of Quadrotors
#       Subject to Motor Delays", 2024). RotorPy's numbering (r1 FL CW, r2 FR CCW, r3 RR CW,
#       r4 RL CCW) is PX4's (3, 1, 4, 2) here; its inertia diag(1.43e-5, 1.43e-5, 2.89e-5)
#       breaks J_x + J_y >= J_z, so [F15]'s tensor is used.
/**/attitude_sim:
  ros__parameters:
    inertia: [16.571710e-6, 16.655602e-6, 29.261652e-6]    # kg m^2, [F15] diagonal
    inertia_products: [0.830806e-6, 0.718277e-6, 1.800197e-6]  # kg m^2, [F15] J_xy, J_xz, J_yz
    max_angular_velocity: [30.0, 30.0, 30.0]  # rad/s, the package default
    step_size: 0.002                          # s, 500 Hz: the Crazyflie firmware's attitude/rate loop
    actuation: motors                         # motor_cmd (sensor_msgs/JointState, rad/s)
    rotor_geometry: quad_x                    # [F15]/[RP] X layout, PX4 numbering
    rotor_arm_length: 0.046                   # m, [F15] 92 mm motor to motor / 2
    thrust_coefficient: 2.3e-08               # N/(rad/s)^2, [RP] k_eta (14.5 g at 2500 rad/s)
    drag_coefficient: 7.8e-10                 # N m/(rad/s)^2, [RP] k_m
    rotor_min_speed: 0.0                      # rad/s, [RP] rotor_speed_min
    rotor_max_speed: 2500.0                   # rad/s, [RP] rotor_speed_max
    rotor_time_constant_up: 0.072             # s, [RP] tau_m (Eschmann et al. 2024)
    rotor_time_constant_down: 0.072           # s, [RP] one constant both ways
    rotor_inertia: 0.0                        # kg m^2, not in [F15] or [RP]: off
/**/attitude_controller:
  ros__parameters:
    output: motors                            # allocate to rotor speeds on motor_cmd
    hover_thrust: 0.26477955                  # N, m g: [F15] 0.027 kg x 9.80665 m/s^2
    inertia: [16.571710e-6, 16.655602e-6, 29.261652e-6]  # kg m^2, [F15], feed-forward
    # Tuned here for this plant (study closed-loop with --params and --controller this
    # file): the 72 ms rotor lag caps the rate loop near 12 rad/s.
    attitude_gain: [3.5, 3.5, 3.5]            # 1/s
    rate_gain: [2.0e-4, 2.0e-4, 3.5e-4]       # N m s/rad, ~12 rad/s x J
    rate_integral_gain: [1.2e-4, 1.2e-4, 2.1e-4]  # N m/rad
    rate_derivative_gain: [0.0, 0.0, 0.0]     # N m s^2/rad
    integral_limit: [0.004, 0.004, 0.004]     # N m, half the authority
    max_torque: [0.0086, 0.0086, 0.0089]      # N m, single-axis authority of the rotors at hover
    rotor_geometry: quad_x                    # the allocation's mixer: the plant's, healthy
    rotor_arm_length: 0.046                   # = attitude_sim's (healthy)
    thrust_coefficient: 2.3e-08               # = attitude_sim's (healthy)
    drag_coefficient: 7.8e-10                 # = attitude_sim's (healthy)
    rotor_min_speed: 0.0                      # = attitude_sim's (healthy)
    rotor_max_speed: 2500.0                   # = attitude_sim's (healthy)
