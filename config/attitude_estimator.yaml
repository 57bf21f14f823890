# attitude_estimator parameters: the defaults (SI units), imu_filter_madgwick's names where
# the two overlap (use_mag, world_frame, gain, declination); see docs/sensing.md.
/**/attitude_estimator:        # any namespace, as the other nodes
  ros__parameters:
    use_mag: true                     # fuse imu/mag for the heading (read-only)
    world_frame: enu                  # enu, ned or nwu (read-only)
    gain: 2.0                         # 1/s, k_P of the complementary filter
    bias_gain: 0.02                   # 1/s^2, k_I of the gyro bias estimate
    declination: 0.059724701957970805  # rad, east of north: attitude_sim's default field (3.422 deg)
    initialize_from_sample: true      # start from the first sample's attitude
    initial_orientation: [0.0, 0.0, 0.0, 1.0]  # [x, y, z, w] when not from the sample
    frame_id: base_link               # IMU frame that imu/data_raw and imu/mag carry (or '')
    lockstep: false                   # true: reliable, one estimate per raw sample (read-only)
    max_update_interval: 0.5          # s; a longer stamp gap restarts the time base
