"""How well a network fits the discounted returns in a run's replay buffer, with the
observation's positions in metres and scaled (a check of SacConfig.position_scale outside the
learning loop).

    python bench/return_fit.py RUN_DIR [--scales 1,10] [--steps 6000] [--gamma 0.95]

RUN_DIR holds checkpoints/replay_buffer.pkl (sct_learner.training).  The target of each
transition is the discounted return that followed it in its episode (to the episode's end,
terminated or cut short); a two-layer network of 150 ReLU units (the baselines' width) reads
observation and action, 20,000 transitions are held out, and the held-out mean squared error
is printed every quarter of the steps for each scale.  Same seed, same minibatches for every
scale.
"""
import argparse
import pathlib
import sys

import numpy as np
import torch
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.torch_layers import create_mlp


def discounted_returns(rewards, dones, gamma):
    """G_t = r_t + gamma G_{t+1}, starting again after every transition whose done is set."""
    out = np.zeros(len(rewards))
    g = 0.0
    for i in range(len(rewards) - 1, -1, -1):
        if dones[i]:
            g = 0.0
        g = rewards[i] + gamma * g
        out[i] = g
    return out


def fit(x, g, train, test, scale, steps, seed):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    factors = torch.ones(x.shape[1])
    factors[:3] = scale
    net = torch.nn.Sequential(*create_mlp(x.shape[1], 1, [150, 150]))  # as SB3 builds a critic
    opt = torch.optim.Adam(net.parameters(), 3e-4)
    xs, gs = torch.as_tensor(x) * factors, torch.as_tensor(g)
    errors = []
    for step in range(1, steps + 1):
        batch = torch.as_tensor(rng.choice(train, 256))
        loss = ((net(xs[batch])[:, 0] - gs[batch]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % max(1, steps // 4) == 0:
            with torch.no_grad():
                errors.append((step, float(((net(xs[test])[:, 0] - gs[test]) ** 2).mean())))
    return errors


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('run', type=pathlib.Path)
    ap.add_argument('--scales', default='1,10', help='position scales to compare (default 1,10)')
    ap.add_argument('--steps', type=int, default=6000)
    ap.add_argument('--gamma', type=float, default=0.95)
    ap.add_argument('--seed', type=int, default=0)
    args = ap.parse_args(argv)
    path = args.run / 'checkpoints' / 'replay_buffer.pkl'
    if not path.exists():
        sys.exit(f'return_fit: no replay buffer at {path}')
    torch.set_num_threads(1)
    buf = load_from_pkl(path)
    n = buf.buffer_size if buf.full else buf.pos
    if n < 40_000:
        sys.exit(f'return_fit: {path} holds {n} transitions, fewer than the 40,000 this needs')
    x = np.concatenate([buf.observations[:n, 0], buf.actions[:n, 0]], 1).astype(np.float32)
    g = discounted_returns(buf.rewards[:n, 0], buf.dones[:n, 0], args.gamma).astype(np.float32)
    order = np.random.default_rng(args.seed).permutation(n)
    test, train = order[:20_000], order[20_000:]
    print(f'{path}: {n} transitions, held-out return variance {g[test].var():.3f}')
    for scale in (float(s) for s in args.scales.split(',')):
        errors = fit(x, g, train, test, scale, args.steps, args.seed)
        print(f'position scale {scale:g}: held-out MSE ' +
              ', '.join(f'{e:.3f} at {s}' for s, e in errors))


if __name__ == '__main__':
    main()
