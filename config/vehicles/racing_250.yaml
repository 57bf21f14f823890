# A 250 mm racing quad: the Agilicious / NeuroBEM quadrotor of the UZH Robotics and
# Perception Group (5-inch props, 0.25 m motor to motor diagonal).
# [AG] P. Foehn et al., "Agilicious: Open-source and open-hardware agile quadrotor for
#      vision-based flight", Science Robotics 7(67), 2022, and L. Bauersfeld et al.,
#      "NeuroBEM: Hybrid Aerodynamic Quadrotor Model", RSS 2021: their quadrotor's mass,
#      inertia, rotor positions (+-0.075, +-0.10) m, thrust map c = 1.562522e-6
#      N/(rad/s)^2, kappa = 0.022 m, motor tau = 0.033 s, speeds 150 to 2800 rad/s, as in
#      flightmare's quadrotor model (github.com/uzh-rpg/flightmare).
/**/attitude_sim:
  ros__parameters:
    inertia: [2.5e-3, 2.1e-3, 4.3e-3]         # kg m^2, [AG]
    max_angular_velocity: [30.0, 30.0, 30.0]  # rad/s, the package default
    step_size: 0.001                          # s, 1 kHz: racing flight controllers' rate loops run 1-8 kHz
    actuation: motors                         # motor_cmd (sensor_msgs/JointState, rad/s)
    # Not square: rotors at (+-0.075, +-0.10) m, so the general geometry with arm angles
    # atan2(0.10, 0.075) = 53.13 deg from +x and length 0.125 m, PX4 numbering and spins.
    rotor_geometry: general                   # rotor positions below, PX4 numbering
    rotor_arm_angles: [-53.13010235415598, 126.86989764584402, 53.13010235415598, -126.86989764584402]  # deg
    rotor_arm_lengths: [0.125, 0.125, 0.125, 0.125]  # m, hypot(0.075, 0.10) [AG]
    rotor_spins: [ccw, ccw, cw, cw]           # PX4's quad X spins
    thrust_coefficient: 1.562522e-06          # N/(rad/s)^2, [AG] thrust map
    drag_coefficient: 3.4375484e-08           # N m/(rad/s)^2, [AG] kappa 0.022 m x k_f
    rotor_min_speed: 150.0                    # rad/s, [AG] motor_omega_min
    rotor_max_speed: 2800.0                   # rad/s, [AG] motor_omega_max
    rotor_time_constant_up: 0.033             # s, [AG] motor_tau
    rotor_time_constant_down: 0.033           # s, [AG] one constant both ways
    rotor_inertia: 0.0                        # kg m^2, not identified in [AG]: off
/**/attitude_controller:
  ros__parameters:
    output: motors                            # allocate to rotor speeds on motor_cmd
    hover_thrust: 7.3746008                   # N, m g: [AG] 0.752 kg x 9.80665 m/s^2
    inertia: [2.5e-3, 2.1e-3, 4.3e-3]         # kg m^2, [AG], feed-forward
    # Tuned here for this plant (rate loop ~40 rad/s against the 33 ms rotor lag).
    attitude_gain: [6.0, 6.0, 6.0]            # 1/s
    rate_gain: [0.1, 0.084, 0.172]            # N m s/rad, 40 rad/s x J
    rate_integral_gain: [1.0, 0.84, 1.72]     # N m/rad
    rate_derivative_gain: [0.0, 0.0, 0.0]     # N m s^2/rad
    integral_limit: [0.36, 0.27, 0.079]       # N m, half the authority
    max_torque: [0.72, 0.54, 0.159]           # N m, single-axis authority of the rotors at hover
    rotor_geometry: general                   # the allocation's mixer: the plant's, healthy
    rotor_arm_angles: [-53.13010235415598, 126.86989764584402, 53.13010235415598, -126.86989764584402]  # = attitude_sim's
    rotor_arm_lengths: [0.125, 0.125, 0.125, 0.125]  # = attitude_sim's
    rotor_spins: [ccw, ccw, cw, cw]           # = attitude_sim's (healthy)
    thrust_coefficient: 1.562522e-06          # = attitude_sim's (healthy)
    drag_coefficient: 3.4375484e-08           # = attitude_sim's (healthy)
    rotor_min_speed: 150.0                    # = attitude_sim's (healthy)
    rotor_max_speed: 2800.0                   # = attitude_sim's (healthy)
