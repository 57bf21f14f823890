# The campaign of examples/ppo_attitude.onnx, the PPO policy examples/train_ppo.py trained
# (--timesteps 150000 --seed 0, Stable-Baselines3 2.9.2, torch 2.13.0): from the
# package's folder,
#   study campaign --config examples/ppo_campaign.yaml --out out/ppo
campaign: {runs: 1024, duration: 4.0, seed: 0, block: 512}
controller: {kind: policy, target: examples/ppo_attitude.onnx, observation: attitude_error}
inertia: {scale: {uniform: [0.8, 1.2]}}
initial_angular_velocity: [{uniform: [-0.2, 0.2]}, {uniform: [-0.2, 0.2]}, 0.0]
setpoint: {time: 0.5, roll: {uniform: [-0.5, 0.5]}, pitch: {uniform: [-0.5, 0.5]},
           yaw: {uniform: [-0.3, 0.3]}}
pass: {final_error: 0.1, peak_error: 0.5}
