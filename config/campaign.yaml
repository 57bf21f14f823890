# A Monte Carlo campaign of the closed loop (study campaign --config config/campaign.yaml).
# Every key, its unit and its rule: docs/campaigns.md. SI units (s, rad, kg m^2, N m).
# A value is a number (fixed) or a bounded distribution: {uniform: [lo, hi]},
# {loguniform: [lo, hi]}, {choice: [...]}, optionally with zero: p (0.0 with probability p).
campaign:
  runs: 10000               # closed-loop runs
  duration: 4.0             # s per run (320 steps of 0.0125 s)
  seed: 1                   # the campaign's seed: run i's draws depend on it, block and i
  block: 4096               # runs per block: the unit of work, sampling and resume
vehicle:                    # attitude_sim parameters held fixed
  step_size: 0.0125         # s
  max_torque: [0.1, 0.1, 0.1]                 # N m
  max_angular_velocity: [30.0, 30.0, 30.0]    # rad/s
  publish_decimation: 1     # the gyro samples on published steps
controller:                 # attitude_controller parameters held fixed (its defaults)
  inertia: [0.002, 0.002, 0.004]              # kg m^2, the feed-forward's nominal model
  max_torque: [0.1, 0.1, 0.1]                 # N m
inertia:                    # J = scale (jx, jy, ratio (jx + jy)): a rigid body for every draw
  scale: {uniform: [0.8, 1.2]}                # 1, the vehicle's size (+-20 %)
  jx: {uniform: [0.0019, 0.0021]}             # kg m^2 before scale
  jy: {uniform: [0.0019, 0.0021]}             # kg m^2 before scale
  ratio: {uniform: [0.9, 0.97]}               # J_z / (J_x + J_y), <= 1 (1: a flat plate)
  products: [{uniform: [-2.0e-5, 2.0e-5]}, 0.0, 0.0]   # J_xy, J_xz, J_yz, kg m^2 before scale
actuator_time_constant: {uniform: [0.00625, 0.03], zero: 0.25}   # s: off, or >= step_size / 2
gyro:
  noise_density: {uniform: [0.0, 2.0e-4]}     # rad/s/sqrt(Hz) (an MPU-6000: 8.7e-5)
  bias_random_walk: 3.88e-5                   # rad/s^2/sqrt(Hz)
  bias: [{uniform: [-0.005, 0.005]}, {uniform: [-0.005, 0.005]}, 0.0]   # rad/s
initial_angular_velocity: [{uniform: [-0.5, 0.5]}, {uniform: [-0.5, 0.5]}, 0.0]   # rad/s
disturbance:                # one profile of the scenario node: zero, constant, step, gust, turbulence
  profile: gust             # while holding level, before the step
  torque: [{uniform: [-0.03, 0.03]}, {uniform: [-0.03, 0.03]}, 0.0]   # N m
  start: {uniform: [0.2, 0.8]}                # s
  duration: {uniform: [0.05, 0.2]}            # s (end = start + duration)
setpoint:                   # level until time, then a step to roll, pitch, yaw
  time: 1.5                 # s
  roll: {uniform: [-0.6, 0.6]}                # rad
  pitch: {uniform: [-0.6, 0.6]}               # rad
  yaw: {uniform: [-0.3, 0.3]}                 # rad
gains:                      # sampled controller gains, one draw per axis
  rate_gain: [{uniform: [0.056, 0.084]}, {uniform: [0.056, 0.084]}, 0.14]   # N m s/rad
  attitude_gain: [{uniform: [8.0, 12.0]}, {uniform: [8.0, 12.0]}, 5.0]      # 1/s
faults:
  motor_efficiency: 1.0     # no fault (motor faults: config/campaign_motors.yaml)
metrics:
  settling_band: 0.02       # of the step angle
  transient: 1.0            # s after the step not counted in peak_error
pass:                       # a run passes when no threshold is exceeded and it did not diverge
  rise_time: 0.5            # s
  overshoot: 25.0           # %
  settling_time: 1.0        # s
  peak_error: 0.1           # rad, outside the transient
  final_error: 0.02         # rad
  clamped: false            # the rate clamp must not act
