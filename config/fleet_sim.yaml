# fleet_sim parameters: four study vehicles in one process (SI units). Every attitude_sim
# parameter but lockstep, lockstep_handshake and tf_rate is here, shared by all vehicles;
# a vehicle overrides inertia, initial_angular_velocity or initial_orientation under its name.
/**/fleet_sim:                 # any namespace
  ros__parameters:
    vehicles: [uav0, uav1, uav2, uav3]        # topics /uav0/torque_cmd ... (read-only)
    inertia: [0.002, 0.002, 0.004]            # kg m^2, principal [J_x, J_y, J_z]
    max_torque: [0.1, 0.1, 0.1]               # N m, per-axis saturation of torque_cmd
    max_angular_velocity: [30.0, 30.0, 30.0]  # rad/s, per-axis clamp after each step
    step_size: 0.0125                         # s, RK4 step (read-only)
    initial_angular_velocity: [0.0, 0.0, 0.0]  # rad/s at start
    command_timeout: 0.5                      # s of simulated time; 0.0 = never expire
    initial_orientation: [0.0, 0.0, 0.0, 1.0]  # quaternion [x, y, z, w], normalised on use
    real_time_factor: 1.0                     # simulated s per wall s; 0.0 = as fast as possible
    publish_clock: false                      # publish /clock from zero (read-only)
    publish_decimation: 1                     # publish every n-th step
    frame_id: base_link                       # body frame of every vehicle's messages
    world_frame_id: world                     # fixed frame of pose
    inertia_products: [0.0, 0.0, 0.0]         # kg m^2; non-zero: every vehicle a full tensor
    actuator_time_constant: 0.0               # s, first-order torque lag; 0.0 = none
    gyro_noise_density: 0.0                   # rad/s/sqrt(Hz), white noise on imu
    gyro_bias_random_walk: 0.0                # rad/s^2/sqrt(Hz), bias random walk on imu
    gyro_bias: [0.0, 0.0, 0.0]                # rad/s, gyro bias at start and after reset
    noise_seed: 0                             # vehicle i's gyro stream is seeded noise_seed + i
    # Sensing: each vehicle's imu/data_raw and imu/mag, noise off (their truth).
    gravity: 9.80665                          # m/s^2; level at rest reads +g on z
    imu_offset: [0.0, 0.0, 0.0]               # m, IMU position from the fixed pivot (body frame)
    accelerometer_noise_density: 0.0          # m/s^2/sqrt(Hz)
    accelerometer_bias_random_walk: 0.0       # m/s^3/sqrt(Hz)
    accelerometer_bias: [0.0, 0.0, 0.0]       # m/s^2 at start and after reset
    magnetic_field: [1.2868e-06, 2.15199e-05, -4.32424e-05]  # T, ENU: WMM2025, Zurich, 2025.0
    magnetometer_noise_density: 0.0           # T/sqrt(Hz)
    magnetometer_bias: [0.0, 0.0, 0.0]        # T, hard iron
    imu_frame_id: ''                          # frame of imu/data_raw, imu/mag; '' = frame_id
    uav1:
      inertia: [0.003, 0.003, 0.005]          # kg m^2: a heavier airframe
    uav2:
      initial_angular_velocity: [0.5, 0.0, 0.0]  # rad/s: starts rolling
