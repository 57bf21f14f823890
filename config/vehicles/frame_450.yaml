# A 450 mm frame (DJI F450 class, 10-inch props).
# [QQ] Q. Quan, "Introduction to Multicopter Design and Control", Springer 2017: its
#      example quadcopter's parameters as the book's Simulink model (RflySim) sets them:
#      uavMass 1.4 kg, uavJ diag(0.0211, 0.0219, 0.0366) kg m^2, uavR 0.225 m, rotorCt
#      1.105e-5 N/(rad/s)^2, rotorCm 1.779e-7 N m/(rad/s)^2, motorJm 1.287e-4 kg m^2,
#      motorT 0.02 s (other transcriptions of the example give 0.0136 s), and the throttle
#      map w = Cr sigma + wb, Cr 1148 rad/s, wb -141.4 rad/s, sigma in [0, 1].
/**/attitude_sim:
  ros__parameters:
    inertia: [0.0211, 0.0219, 0.0366]         # kg m^2, [QQ] uavJ
    max_angular_velocity: [30.0, 30.0, 30.0]  # rad/s, the package default
    step_size: 0.0025                         # s, 400 Hz: PX4's default rate loop (IMU_GYRO_RATEMAX)
    actuation: motors                         # motor_cmd (sensor_msgs/JointState, rad/s)
    rotor_geometry: quad_x                    # PX4 numbering
    rotor_arm_length: 0.225                   # m, [QQ] uavR (450 mm motor to motor)
    thrust_coefficient: 1.105e-05             # N/(rad/s)^2, [QQ] rotorCt
    drag_coefficient: 1.779e-07               # N m/(rad/s)^2, [QQ] rotorCm
    rotor_min_speed: 0.0                      # rad/s, [QQ] Cr 0 + wb < 0: clipped at rest
    rotor_max_speed: 1006.6                   # rad/s, [QQ] Cr 1 + wb = 1148 - 141.4
    rotor_time_constant_up: 0.02              # s, [QQ] motorT
    rotor_time_constant_down: 0.02            # s, [QQ] one constant both ways
    rotor_inertia: 1.287e-04                  # kg m^2, [QQ] motorJm: the gyroscopic torque is on
/**/attitude_controller:
  ros__parameters:
    output: motors                            # allocate to rotor speeds on motor_cmd
    hover_thrust: 13.72931                    # N, m g: [QQ] 1.4 kg x 9.80665 m/s^2
    inertia: [0.0211, 0.0219, 0.0366]         # kg m^2, [QQ], feed-forward
    # Tuned here for this plant (rate loop ~30 rad/s against the 20 ms rotor lag).
    attitude_gain: [8.0, 8.0, 6.0]            # 1/s
    rate_gain: [0.633, 0.657, 1.098]          # N m s/rad, 30 rad/s x J
    rate_integral_gain: [4.75, 4.93, 8.24]    # N m/rad
    rate_derivative_gain: [0.0, 0.0, 0.0]     # N m s^2/rad
    integral_limit: [1.09, 1.09, 0.11]        # N m, half the authority
    max_torque: [2.18, 2.18, 0.22]            # N m, single-axis authority of the rotors at hover
    rotor_geometry: quad_x                    # the allocation's mixer: the plant's, healthy
    rotor_arm_length: 0.225                   # = attitude_sim's (healthy)
    thrust_coefficient: 1.105e-05             # = attitude_sim's (healthy)
    drag_coefficient: 1.779e-07               # = attitude_sim's (healthy)
    rotor_min_speed: 0.0                      # = attitude_sim's (healthy)
    rotor_max_speed: 1006.6                   # = attitude_sim's (healthy)
