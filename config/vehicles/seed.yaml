# The seed's body (the reference study's J and step) driven by its rotors: actuation motors.
# config/params.yaml is the same body in torque mode (the seed's +-0.1 N m box).
#
# The seed has no rotors of its own: these are derived for it, and are the parameters'
# defaults. A quad X of a 250 mm class frame (the size whose inertia the seed's J matches,
# cf. racing_250.yaml's 2.5e-3/2.1e-3/4.3e-3 kg m^2), mass 0.5 kg, thrust-to-weight 2 at
# 1000 rad/s, drag/thrust ratio 0.016 m and Gazebo's spin-up/down constants of PX4's x500.
# Its polytope at hover holds +-0.43 N m of roll or pitch but only +-0.078 N m of yaw: the
# seed's box overstates yaw (docs/rotors.md, study authority).
/**/attitude_sim:
  ros__parameters:
    inertia: [0.002, 0.002, 0.004]            # kg m^2, the seed's (reference study)
    max_angular_velocity: [30.0, 30.0, 30.0]  # rad/s, the seed's rate clamp
    step_size: 0.0125                         # s, the seed's RK4 step
    actuation: motors                         # motor_cmd (sensor_msgs/JointState, rad/s)
    rotor_geometry: quad_x                    # PX4 numbering: 1 FR CCW, 2 RL CCW, 3 FL CW, 4 RR CW
    rotor_arm_length: 0.125                   # m, centre to rotor axis: 250 mm motor to motor
    thrust_coefficient: 2.4516625e-06         # N/(rad/s)^2: 4 k_f (1000 rad/s)^2 = 2 m g, m = 0.5 kg
    drag_coefficient: 3.92266e-08             # N m/(rad/s)^2: 0.016 m k_f (momentConstant of PX4's gz x500)
    rotor_min_speed: 0.0                      # rad/s
    rotor_max_speed: 1000.0                   # rad/s, where the thrust is 2 m g
    rotor_time_constant_up: 0.0125            # s, timeConstantUp of PX4's gz x500 motor model
    rotor_time_constant_down: 0.025           # s, timeConstantDown of the same
    rotor_inertia: 0.0                        # kg m^2, no gyroscopic torque (not derived)
/**/attitude_controller:
  ros__parameters:
    output: motors                            # allocate to rotor speeds on motor_cmd
    hover_thrust: 4.903325                    # N, m g = 0.5 kg x 9.80665 m/s^2
    # The controller's own defaults (config/attitude_controller.yaml): the seed's gains.
    inertia: [0.002, 0.002, 0.004]            # kg m^2, for the feed-forward
    rotor_geometry: quad_x                    # the allocation's mixer: the plant's, healthy
    rotor_arm_length: 0.125                   # = attitude_sim's (healthy)
    thrust_coefficient: 2.4516625e-06         # = attitude_sim's (healthy)
    drag_coefficient: 3.92266e-08             # = attitude_sim's (healthy)
    rotor_min_speed: 0.0                      # = attitude_sim's (healthy)
    rotor_max_speed: 1000.0                   # = attitude_sim's (healthy)
