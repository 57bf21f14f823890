# scenario parameters for the closed-loop demo: the closed-loop study's attitude steps on
# attitude_setpoint (30 degrees of roll, then pitch, then yaw, 1.5 s each), nothing on the
# torque topics (attitude_controller commands the torque). Angles in rad (SI units).
/**/scenario:                  # any namespace
  ros__parameters:
    rate: 100.0               # Hz, messages per second on attitude_setpoint
    duration: 5.0             # s of the node's clock; 0.0 = until stopped
    frame_id: base_link       # body frame (unused here: the torque topics are off)
    world_frame_id: world     # frame the attitude setpoint is relative to
    wait_for_subscribers: 1   # subscribers attitude_setpoint needs before t = 0
    torque_cmd:
      profile: 'off'
    disturbance:
      profile: 'off'
    attitude_setpoint:
      profile: attitude_steps
      times: [0.5, 2.0, 3.5]                        # s
      roll: [0.5235987755982988, 0.0, 0.0]          # rad: 30 degrees, then level
      pitch: [0.0, 0.5235987755982988, 0.0]         # rad
      yaw: [0.0, 0.0, 0.5235987755982988]           # rad
