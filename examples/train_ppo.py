#!/usr/bin/env python3
r"""
Train a PPO policy on the attitude env with Stable-Baselines3, export it to ONNX, fly it.

The package never needs torch: this script runs in a virtualenv of its own with
``examples/requirements-ppo.txt`` (torch, Stable-Baselines3 and the package's numpy,
gymnasium and numba pins), the package on ``PYTHONPATH``:

    python3 -m venv .venv-ppo
    .venv-ppo/bin/pip install -r examples/requirements-ppo.txt
    PYTHONPATH=$PWD .venv-ppo/bin/python examples/train_ppo.py --timesteps 150000 \
        --out out/ppo

PPO (SB3's ``MlpPolicy``, 64 x 64 tanh) learns on ``quad_attitude_sim/Attitude-v0``,
the env task's observation ``attitude_error`` (9 values: the error vector, the rates,
the last action) and its action (the torque as a fraction of ``max_torque``, in
[-1, 1]), the setpoint within ``--setpoint-angle`` rad of level. The export follows
SB3's documented recipe: an ``nn.Module`` wrapping the policy returns its
deterministic action (the Gaussian's mean, before any clip: the campaign clips it to
[-1, 1] as ``predict(deterministic=True)`` does), ``torch.onnx.export`` with a dynamic
batch axis. The script checks the ONNX file against ``model.predict(deterministic=True)``
on observations of the env, then writes ``policy.onnx`` and a campaign configuration
beside it and prints how to fly it with the package's own venv (onnxruntime):

    study campaign --config out/ppo/campaign.yaml --controller policy:out/ppo/policy.onnx
"""

import argparse
import os
import sys
import time

import gymnasium
import numpy as np

import quad_attitude_sim.envs  # noqa: F401  (registers quad_attitude_sim/Attitude-v0)

ENV_ID = 'quad_attitude_sim/Attitude-v0'

# The campaign the policy is flown in: the shipped campaign's vehicle with 30 degree-class
# steps and the thresholds of docs/campaigns.md's examples.
CAMPAIGN = """\
# Written by examples/train_ppo.py: the PPO policy's campaign.
campaign: {{runs: {runs}, duration: 4.0, seed: 0, block: {block}}}
controller: {{kind: policy, target: {target}, observation: attitude_error}}
inertia: {{scale: {{uniform: [0.8, 1.2]}}}}
initial_angular_velocity: [{{uniform: [-0.2, 0.2]}}, {{uniform: [-0.2, 0.2]}}, 0.0]
setpoint: {{time: 0.5, roll: {{uniform: [-0.5, 0.5]}}, pitch: {{uniform: [-0.5, 0.5]}},
           yaw: {{uniform: [-0.3, 0.3]}}}}
pass: {{final_error: 0.1, peak_error: 0.5}}
"""


def _arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--timesteps', type=int, default=200_000,
                        help='PPO environment steps (default: 200000)')
    parser.add_argument('--envs', type=int, default=8, help='parallel envs (default: 8)')
    parser.add_argument('--seed', type=int, default=0, help='the training seed (default: 0)')
    parser.add_argument('--setpoint-angle', type=float, default=0.8,
                        help='largest setpoint angle from level in rad (default: 0.8)')
    parser.add_argument('--runs', type=int, default=1024,
                        help="the campaign's runs, in the written configuration (default: 1024)")
    parser.add_argument('--out', default=os.path.join('out', 'ppo'), metavar='DIR',
                        help='folder for policy.onnx, ppo.zip and campaign.yaml (default: '
                             'out/ppo)')
    return parser.parse_args(argv)


class DeterministicPolicy:
    """Factory of SB3's ONNX wrapper (torch imported by the caller only)."""

    @staticmethod
    def module(policy):
        """Return an nn.Module mapping observations (batch, 9) to the mean action (batch, 3)."""
        import torch

        class Wrapper(torch.nn.Module):
            def __init__(self, policy):
                super().__init__()
                self.policy = policy

            def forward(self, observation):
                # SB3's policy(obs, deterministic=True) returns (actions, values, log_prob);
                # the actions of a Box space are the Gaussian's mean, not clipped.
                return self.policy(observation, deterministic=True)[0]
        return Wrapper(policy)


def export(model, path):
    """Export model's deterministic policy to the ONNX file path, batch axis dynamic."""
    import torch
    wrapper = DeterministicPolicy.module(model.policy).eval()
    dummy = torch.zeros((1,) + model.observation_space.shape, dtype=torch.float32)
    axes = {'observation': {0: 'batch'}, 'action': {0: 'batch'}}
    with torch.no_grad():
        torch.onnx.export(wrapper, (dummy,), path, input_names=['observation'],
                          output_names=['action'], dynamic_axes=axes, opset_version=17,
                          dynamo=False)


def check(model, path, env, count=256):
    """Return the largest |ONNX action clipped - predict(deterministic=True)| over count obs."""
    import onnxruntime
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    session = onnxruntime.InferenceSession(path, options, providers=['CPUExecutionProvider'])
    observations = []
    obs, _ = env.reset(seed=12345)
    rng = np.random.default_rng(1)
    while len(observations) < count:
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        if terminated or truncated:
            obs, _ = env.reset()
    batch = np.array(observations, dtype=np.float32)
    onnx_action = np.clip(session.run(None, {'observation': batch})[0], -1.0, 1.0)
    sb3_action, _ = model.predict(batch, deterministic=True)
    return float(np.abs(onnx_action - sb3_action).max())


def main(argv=None):
    """Train, export, check and print the campaign's command; return the exit status."""
    args = _arguments(argv)
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError as error:
        print(f'train_ppo: needs torch and stable-baselines3 (pip install -r '
              f'examples/requirements-ppo.txt in a venv of its own): {error}', file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    os.makedirs(args.out, exist_ok=True)
    options = {'setpoint_angle': args.setpoint_angle, 'initial_angle': args.setpoint_angle,
               'initial_rate': 0.5}
    envs = make_vec_env(ENV_ID, n_envs=args.envs, seed=args.seed, env_kwargs=options)
    model = PPO('MlpPolicy', envs, seed=args.seed, n_steps=256, batch_size=256,
                learning_rate=3e-4, gamma=0.99, verbose=0, device='cpu')
    started = time.monotonic()
    model.learn(total_timesteps=args.timesteps)
    trained = time.monotonic() - started
    model.save(os.path.join(args.out, 'ppo.zip'))
    path = os.path.join(args.out, 'policy.onnx')
    export(model, path)
    env = gymnasium.make(ENV_ID, **options)
    difference = check(model, path, env)
    returns = []
    for episode in range(8):
        obs, _ = env.reset(seed=1000 + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    config = os.path.join(args.out, 'campaign.yaml')
    block = min(args.runs, 512)
    with open(config, 'w') as f:
        f.write(CAMPAIGN.format(runs=args.runs, block=block, target=os.path.abspath(path)))
    print(f'trained PPO for {args.timesteps} steps in {trained:.1f} s; mean return of 8 '
          f'deterministic episodes {np.mean(returns):.2f}')
    print(f'wrote {path} ({os.path.getsize(path)} bytes): its clipped action equals '
          f'predict(deterministic=True) within {difference:.2e}')
    print(f'wrote {config}; fly it with the package (in its own venv):')
    print(f'  study campaign --config {config} --controller policy:{path} --out '
          f'{os.path.join(args.out, "campaign")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
