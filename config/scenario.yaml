# scenario parameters: the study's time series (SI units). Each topic's profile is a
# block of profile kind and values; see quad_attitude_sim/profiles.py for every kind.
/**/scenario:                  # any namespace
  ros__parameters:
    rate: 100.0               # Hz, messages per second on each topic
    duration: 10.0            # s of the node's clock; 0.0 = until stopped
    frame_id: base_link       # body frame stamped on every message
    wait_for_subscribers: 1   # subscribers each topic needs before t = 0
    torque_cmd:
      profile: sinusoid       # amplitude_i sin(2 pi frequency_i t + phase_i)
      amplitude: [0.05, 0.05, 0.05]                          # N m
      frequency: [1.0, 1.0, 1.0]                             # Hz
      phase: [0.0, 2.0943951023931953, 4.1887902047863905]   # rad: 0, 2 pi/3, 4 pi/3
    disturbance:
      profile: zero
