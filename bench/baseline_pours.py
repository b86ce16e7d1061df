"""Where can a pour succeed without the SCT?  Scripted pours through the baselines' 6-D twist
(the template 'none' that RL-Shaped and RL-Sparse act through), outcome and RL-Shaped's reward
terms per pour position.

A scripted policy lifts the upright thermos to 17 cm over the mug tip, 6 cm further out than
the pour position on its own side of the mug, tilts it 75 deg towards the mug, comes down to
4 cm above the pour position, moves onto it (height `h` over the mug tip, `r` from the mug
axis) and tilts on at `--rate` of the twist's full angular input while holding the tip there.
For every pour position it runs several scenes and prints the outcomes, the tip-to-tip
distance j of the pour position (Eq. 7-8 switch to their pouring branch at j <= near_distance)
and the sums of the tilt and near-bonus terms of Eq. 6-8 over the pour.

With `--noise SD` every input gets Gaussian noise of that standard deviation from the move
onto the pour position on (a stochastic policy's exploration at the spot), and
`--template-param linear_step=M` sets the twist's translation per step at full input;
`--sim-param K=V` changes a field of the simulation (sct_sim.pouring.SimParams), as
`python -m sct_learner.experiment` does.

    python bench/baseline_pours.py --seeds 8 --out bench/results/baseline_pours
    python bench/baseline_pours.py --reward-param near_distance=0.04
    python bench/baseline_pours.py --noise 0.2 --template-param linear_step=0.01
    python bench/baseline_pours.py --sim-param ball_restitution=0.5
"""
from __future__ import annotations

import argparse
import collections
import itertools
import json
import math
import pathlib
import sys

import numpy as np


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--seeds', type=int, default=8, help='scenes per pour position')
    p.add_argument('--first-seed', type=int, default=7000)
    p.add_argument('--heights', default='0.03,0.035,0.04,0.045,0.05',
                   help='pour heights over the mug tip (m)')
    p.add_argument('--radii', default='0.0,0.015,0.027', help='distances from the mug axis (m)')
    p.add_argument('--rate', type=float, default=0.3,
                   help='angular input while pouring (1 = the twist full rate, 6 deg per step)')
    p.add_argument('--reward-param', action='append', default=[], metavar='KEY=VALUE',
                   help="override of RL-Shaped's reward parameters")
    p.add_argument('--template-param', action='append', default=[], metavar='KEY=VALUE',
                   help="override of the twist template's parameters (linear_step, ...)")
    p.add_argument('--sim-param', action='append', default=[], metavar='KEY=VALUE',
                   help="override of the baselines' simulation (SimParams fields, e.g. "
                        "ball_restitution=0.5)")
    p.add_argument('--noise', type=float, default=0.0,
                   help='standard deviation of Gaussian noise on every input from the move '
                        'onto the pour position on (inputs clipped to [-1, 1])')
    p.add_argument('--noise-seed', type=int, default=1)
    p.add_argument('--out', default='', help='folder for pours.json')
    return p.parse_args(argv)


def tilt_deg(tool, mug) -> float:
    return math.degrees(math.acos(float(np.clip(mug.actInv(tool).rotation[2, 2], -1.0, 1.0))))


def pour(backend, seed, h, r, rate, linear_step=0.025, noise=0.0, rng=None):
    """One scripted episode; returns (outcome, detail, tilt-term sum, bonus sum in the pour).

    The twist turns about the template's ``pivot``, so the script takes the tip's swing of a
    step's rotation (the template's own mapping of the angular inputs alone) off its
    translation.
    """
    from sct_core import Scene

    template = backend.engine.template
    mapping = template.state(template.initial_state).input_mapping
    backend.reset(0, seed)
    tool, scene = backend.measured()
    mug = scene['mug_tip']
    start = mug.actInv(tool).translation
    side = np.array([start[0], start[1], 0.0])
    side /= np.linalg.norm(side)
    # Waypoints in the mug tip frame, on the side the thermos starts on.
    high = mug.act(np.array([*(side[:2] * (r + 0.06)), 0.17]))
    above = mug.act(np.array([*(side[:2] * (r + 0.06)), h + 0.04]))
    spot = mug.act(np.array([*(side[:2] * r), h]))
    axis = np.cross(np.array([0.0, 0.0, 1.0]), mug.rotation @ -side)
    axis /= np.linalg.norm(axis)
    phase, tilt_sum, bonus_sum, t = 'lift', 0.0, 0.0, None
    for k in range(400):
        tool, scene = backend.measured()
        goal = {'lift': high, 'tilt': high, 'down': above, 'in': spot, 'pour': spot}[phase]
        a = np.zeros(6)
        gap = np.linalg.norm(goal - tool.translation)
        if phase == 'lift' and gap < 0.005:
            phase = 'tilt'
        elif phase == 'tilt':
            a[3:] = axis
            if tilt_deg(tool, mug) > 75.0:
                phase = 'down'
        elif phase == 'down' and gap < 0.004:
            phase = 'in'
        elif phase == 'in' and gap < 0.003:
            phase = 'pour'
        elif phase == 'pour':
            a[3:] = axis * rate
        swing = mapping.map(np.r_[0.0, 0.0, 0.0, a[3:]], tool, Scene(scene)).translation
        a[:3] = np.clip((goal - tool.translation - swing) / linear_step, -1.0, 1.0)
        if noise and phase in ('in', 'pour'):
            a = np.clip(a + rng.normal(0.0, noise, 6), -1.0, 1.0)
        t = backend.step(0, k, a)
        if phase == 'pour':
            tilt_sum += t.reward_terms.get('tilt', 0.0)
            bonus_sum += t.reward_terms.get('near_bonus', 0.0)
        if t.terminated or t.truncated:
            break
    return t.outcome, t.detail, tilt_sum, bonus_sum


def main(argv=None):
    from sct_learner.experiment import key_values_or_exit
    from sct_sim.env import InProcessBackend

    args = parse_args(sys.argv[1:] if argv is None else argv)
    overrides = key_values_or_exit(args.reward_param, '--reward-param')
    template = key_values_or_exit(args.template_param, '--template-param')
    sim = key_values_or_exit(args.sim_param, '--sim-param')
    backend = InProcessBackend('shaped', reward_overrides=overrides or None,
                               template_parameters=template or None, sim_params=sim or None)
    near = backend.engine.reward.params.near_distance
    linear_step = float(backend.engine.template.parameters['linear_step'])
    rng = np.random.default_rng(args.noise_seed)
    heights = [float(v) for v in args.heights.split(',')]
    radii = [float(v) for v in args.radii.split(',')]
    print(f"RL-Shaped's reward: near_distance {near} m; twist {linear_step} m per step; input "
          f"noise {args.noise}; {args.seeds} scenes per pour position")
    print('| height (m) | from axis (m) | j (m) | success | spill | collision | other | '
          'tilt term in the pour (mean) | near bonus in the pour (mean) |')
    print('|---|---|---|---|---|---|---|---|---|')
    rows = []
    for h, r in itertools.product(heights, radii):
        outcomes = collections.Counter()
        tilts, bonuses = [], []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            outcome, detail, tilt, bonus = pour(backend, seed, h, r, args.rate, linear_step,
                                                args.noise, rng)
            outcomes[outcome] += 1
            tilts.append(tilt)
            bonuses.append(bonus)
            rows.append({'height': h, 'radius': r, 'seed': seed, 'outcome': outcome,
                         'detail': detail, 'tilt_term': tilt, 'near_bonus': bonus})
        n = args.seeds
        other = n - outcomes['success'] - outcomes['spill'] - outcomes['collision']
        print(f'| {h} | {r} | {math.hypot(h, r):.3f} | {outcomes["success"] / n:.2f} | '
              f'{outcomes["spill"] / n:.2f} | {outcomes["collision"] / n:.2f} | {other / n:.2f} | '
              f'{np.mean(tilts):.2f} | {np.mean(bonuses):.2f} |', flush=True)
    if args.out:
        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'pours.json').write_text(json.dumps(
            {'near_distance': near, 'rate': args.rate, 'reward_parameters': overrides,
             'template_parameters': template, 'sim_parameters': sim, 'linear_step': linear_step,
             'noise': args.noise, 'rows': rows}, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
