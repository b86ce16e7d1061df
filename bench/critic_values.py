"""What a trained run's critic expects along its own episodes: SAC's soft value beside the return.

    python bench/critic_values.py runs/fig5-shaped-e0.5/shaped-s0 --episodes 8

Loads the run's model.zip, takes the experiment variant (variant.json beside the run: sim,
template and reward parameters) and the condition (the run's config.yaml), and plays episodes
of fresh scenes with the stochastic policy, as training does.  At every step it estimates the
soft value the critic puts on the state, V(s) = E_a~pi [min(Q1, Q2)(s, a) - alpha log pi(a|s)]
(64 sampled actions, SB3's target), and the discounted return that followed, G = sum gamma^k
r_{t+k} (the entropy term left out).  Prints per episode the outcome, the length, and V and G
at the first step, halfway and at the last three steps; then the means over all episodes of V
and G on each episode's last step and first step.  Where V stays far above G before a spill,
the critic expects more than the episode gives; where V is below zero, ending the episode (a
spill pays Eq. 9's 0) is worth more to the learner than going on.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('run', type=pathlib.Path, help='a run folder with model.zip and config.yaml')
    p.add_argument('--episodes', type=int, default=8)
    p.add_argument('--first-seed', type=int, default=90_000, help='scene seed of the first episode')
    p.add_argument('--samples', type=int, default=64, help='actions sampled per state for V')
    args = p.parse_args(argv)
    for name in ('model.zip', 'config.yaml'):
        if not (args.run / name).exists():
            p.error(f'{args.run} has no {name}')
    if args.episodes < 1 or args.samples < 1:
        p.error(f'--episodes and --samples must be >= 1, got {args.episodes}, {args.samples}')
    return args


def main(argv=None):
    args = parse_args(argv)
    import torch
    import yaml
    from stable_baselines3 import SAC

    from return_fit import discounted_returns  # bench/, beside this script
    from sct_learner.experiment import variant_backend
    from sct_sim.env import SctGymEnv

    torch.set_num_threads(1)
    condition = yaml.safe_load((args.run / 'config.yaml').read_text())['train']['condition']
    vfile = args.run.parent / 'variant.json'
    variant = json.loads(vfile.read_text()) if vfile.exists() else {}
    model = SAC.load(str(args.run / 'model.zip'), device='cpu')
    alpha = float(torch.exp(model.log_ent_coef.detach()))
    gamma = float(model.gamma)
    env = SctGymEnv(variant_backend(condition, variant))
    print(f'{args.run}: condition {condition}, variant {variant or "none"}, alpha {alpha:.4f}, '
          f'target entropy {model.target_entropy}, gamma {gamma}')

    def soft_value(obs):
        o = torch.as_tensor(np.repeat(np.asarray(obs, np.float32)[None], args.samples, 0))
        with torch.no_grad():
            a, logp = model.actor.action_log_prob(o)
            q = torch.min(torch.cat(model.critic(o, a), dim=1), dim=1).values
        return float((q - alpha * logp).mean())

    first, last = [], []
    for ep in range(args.episodes):
        obs, _ = env.reset(seed=args.first_seed + ep)
        values, rewards = [], []
        while True:
            values.append(soft_value(obs))
            action, _ = model.predict(obs, deterministic=False)
            obs, reward, terminated, truncated, info = env.step(action)
            rewards.append(float(reward))
            if terminated or truncated:
                break
        returns = discounted_returns(rewards, np.zeros(len(rewards), bool), gamma)
        n = len(values)
        steps = sorted({0, n // 2, max(0, n - 3), max(0, n - 2), n - 1})
        cells = ' '.join(f'{t}: V {values[t]:+.2f} G {returns[t]:+.2f};' for t in steps)
        print(f'episode {ep + 1} ({info["outcome"]}, {n} steps, return {sum(rewards):+.2f}): '
              f'{cells}')
        first.append((values[0], returns[0]))
        last.append((values[-1], returns[-1]))
    f, l_ = np.array(first), np.array(last)
    print(f'mean over {args.episodes} episodes: first step V {f[:, 0].mean():+.2f} G '
          f'{f[:, 1].mean():+.2f}; last step V {l_[:, 0].mean():+.2f} G {l_[:, 1].mean():+.2f}')
    env.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
