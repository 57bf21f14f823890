# attitude_sim with a real IMU's noise: the ADIS16448-class defaults of PX4's SITL IMU
# plugin (PX4-SITL_gazebo-classic, include/gazebo_imu_plugin.h at commit
# 75781141185afed83204d97403e49e932cd3c6be, kDefaultAdis*: gyro 2 * 35 deg/h/sqrt(Hz) and
# 2 * 4 deg/h/sqrt(h), accelerometer 2 * 2.0e-3 m/s^2/sqrt(Hz) and 2 * 3.0e-3 m/s^3/sqrt(Hz)),
# and the magnetometer noise of its magnetometer plugin (src/gazebo_magnetometer_plugin.cpp,
# kDefaultNoiseDensity 0.4e-3 gauss/sqrt(Hz) = 4e-8 T/sqrt(Hz)). The plugin's biases are
# Gauss-Markov processes with correlation times of 1000 s (gyro) and 300 s (accelerometer);
# here they are random walks (infinite correlation time), the same over minutes. Its turn-on
# biases (0.5 deg/s, 0.196 m/s^2, drawn per start) are left at zero: set gyro_bias and
# accelerometer_bias to try them (an accelerometer bias b tilts any gravity-based estimate by
# about b / g rad). Use it with the other files: --params-file config/params.yaml
# --params-file config/imu_adis16448.yaml (the later file wins).
/**/attitude_sim:
  ros__parameters:
    gyro_noise_density: 3.3937e-04              # rad/s/sqrt(Hz) (2 * 35 deg/h/sqrt(Hz))
    gyro_bias_random_walk: 3.8785e-05           # rad/s^2/sqrt(Hz) (2 * 4 deg/h/sqrt(h))
    accelerometer_noise_density: 4.0e-03        # m/s^2/sqrt(Hz)
    accelerometer_bias_random_walk: 6.0e-03     # m/s^3/sqrt(Hz)
    magnetometer_noise_density: 4.0e-08         # T/sqrt(Hz)
    noise_seed: 1                               # seed of the three sensors' streams
/**/fleet_sim:
  ros__parameters:
    gyro_noise_density: 3.3937e-04
    gyro_bias_random_walk: 3.8785e-05
    accelerometer_noise_density: 4.0e-03
    accelerometer_bias_random_walk: 6.0e-03
    magnetometer_noise_density: 4.0e-08
    noise_seed: 1
