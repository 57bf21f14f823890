# A campaign of the loop with its rotors and their faults (study campaign --config
# config/campaign_motors.yaml): the Crazyflie preset (config/vehicles/crazyflie.yaml), its
# rotors sampled about the preset's, a motor losing efficiency, stuck gyro axes and imu
# dropouts. Every key, its unit and its rule: docs/campaigns.md. SI units.
campaign:
  runs: 4096                # closed-loop runs
  duration: 3.0             # s per run (1500 steps of the preset's 0.002 s)
  seed: 1                   # the campaign's seed
  block: 4096               # runs per block
vehicle:
  actuation: motors         # the rotors in the loop: the controller allocates to 4 speeds
  preset: crazyflie         # vehicle, rotors, step size and the controller's gains
inertia:                    # J = scale (jx, jy, ratio (jx + jy)), the preset's moments
  scale: {uniform: [0.9, 1.1]}                # 1 (+-10 %)
actuator_time_constant: 0.0 # s: must be 0 with the rotors (their own lags act)
gyro:
  noise_density: {uniform: [0.0, 2.0e-4]}     # rad/s/sqrt(Hz)
  bias: [{uniform: [-0.005, 0.005]}, {uniform: [-0.005, 0.005]}, 0.0]   # rad/s
setpoint:                   # level until time, then a step to roll, pitch, yaw
  time: 1.0                 # s
  roll: {uniform: [-0.5, 0.5]}                # rad
  pitch: {uniform: [-0.5, 0.5]}               # rad
  yaw: 0.0                  # rad
rotors:                     # the plant's rotors (the controller allocates with the preset's)
  thrust_coefficient: {uniform: [2.1e-8, 2.5e-8]}   # N/(rad/s)^2, k_f (+-9 %)
  drag_coefficient: {uniform: [7.0e-10, 8.6e-10]}   # N m/(rad/s)^2, k_m (+-10 %)
  arm_length: 0.046         # m
  time_constant_up: {uniform: [0.05, 0.09]}         # s
  time_constant_down: {uniform: [0.05, 0.09]}       # s
  inertia: 0.0              # kg m^2, J_r (no gyroscopic torque)
  min_speed: 0.0            # rad/s
  max_speed: {uniform: [2300.0, 2500.0]}            # rad/s
faults:                     # one fault schedule per run
  motor_efficiency: {uniform: [0.9, 1.0], zero: 0.02}   # in [0, 1]; 0: a lost motor
  motor: {choice: [1, 2, 3, 4]}               # the rotor that loses it
  time: {uniform: [0.0, 3.0]}                 # s, from then on
  gyro_stuck_axes: {choice: ['', '', '', 'z']}  # stuck from gyro_stuck_time
  gyro_stuck_time: {uniform: [1.5, 3.0]}      # s
  imu_dropout: {uniform: [0.005, 0.05], zero: 0.5}  # s without imu (0: none)
  imu_dropout_time: {uniform: [0.5, 2.5]}     # s
pass:                       # about half the runs pass: failure follows the motor's loss
  peak_error: 0.3           # rad, outside the transient
  final_error: 0.1          # rad
