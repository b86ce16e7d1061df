"""Map the envelope of safe pours: scripted pours through the pouring SCT, outcome per setting.

A scripted policy drives the thermos straight to an entry point near the template's pour point
(Translational and Tilt), then in Pour tilts towards the mug at a constant fraction of the
template's tilt rate while holding a constant z input (or, with `--z random`, a new random one
every step: the z exploration of a policy).  For every (entry offset, tilt rate, z
input) it runs several scenes and records the episode outcome and, per ball, where it left the
thermos and where it went (sct_sim.pour_trace).  Prints a table and writes JSON (and a figure
of the ball exits) to --out.

    python bench/pour_envelope.py --seeds 20 --out bench/results/pour_envelope
"""
from __future__ import annotations

import argparse
import collections
import itertools
import json
import pathlib
import sys
import time

import numpy as np


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--seeds', type=int, default=10, help='scenes per setting')
    p.add_argument('--first-seed', type=int, default=1000)
    p.add_argument('--entry', default='0,0,0;0,0.02,0;0,-0.02,0;0,0,0.02;0.02,0,0',
                   help='entry offsets from the pour point, mug frame (m): "x,y,z;x,y,z"')
    p.add_argument('--rates', default='0.25,0.5,1.0',
                   help='tilt input in Pour as a fraction of the template tilt rate')
    p.add_argument('--z', default='0,-0.5,0.5',
                   help="z input held in Pour; 'random': a new uniform one every step")
    p.add_argument('--template-param', action='append', default=[], metavar='KEY=VALUE')
    p.add_argument('--out', default='', help='folder for envelope.json and exits.png')
    return p.parse_args(argv)


def pour(backend, seed, goal, rate, z):
    """One scripted episode; returns (outcome, detail, ball reports).  z: the z input held in
    Pour, or 'random' for a new uniform one in [-1, 1] every step (seeded by the scene)."""
    from sct_sim.scripted import SctPourScript
    noise = np.random.default_rng(seed) if z == 'random' else None
    script = SctPourScript(tuple(goal), rate, 0.0 if noise else z,
                           backend.engine.template.parameters['step_translation'])
    t = backend.reset(0, seed)
    for k in range(400):
        if noise is not None:
            script.z = float(noise.uniform(-1.0, 1.0))
        t = backend.step(0, k, script(t.observation, t.state))
        if t.terminated or t.truncated:
            break
    return t.outcome, t.detail, list(t.balls)


def main(argv=None):
    from sct_learner.experiment import key_values_or_exit
    from sct_sim.env import InProcessBackend

    args = parse_args(sys.argv[1:] if argv is None else argv)
    overrides = key_values_or_exit(args.template_param, '--template-param')
    backend = InProcessBackend('sct-shaped', template_parameters=overrides or None)
    P = backend.engine.template.parameters
    point = np.array([0.0, P['pour_offset'], P['pour_height']])
    entries = [tuple(float(v) for v in e.split(',')) for e in args.entry.split(';')]
    rates = [float(v) for v in args.rates.split(',')]
    zs = [v if v == 'random' else float(v) for v in args.z.split(',')]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    rows, t0 = [], time.monotonic()
    print(f'pour point {point.tolist()} (mug frame), {args.seeds} scenes per setting')
    print('| entry offset (m) | tilt input | z input | success | spill | other | ball fates |')
    print('|---|---|---|---|---|---|---|')
    for entry, rate, z in itertools.product(entries, rates, zs):
        outcomes, fates = collections.Counter(), collections.Counter()
        for seed in seeds:
            outcome, detail, balls = pour(backend, seed, point + np.array(entry), rate, z)
            outcomes[outcome] += 1
            fates.update(b['fate'] for b in balls)
            rows.append({'entry': entry, 'rate': rate, 'z': z, 'seed': seed,
                         'outcome': outcome, 'detail': detail, 'balls': balls})
        n = sum(outcomes.values())
        other = n - outcomes['success'] - outcomes['spill']
        print(f'| {entry} | {rate} | {z} | {outcomes["success"] / n:.2f} | '
              f'{outcomes["spill"] / n:.2f} | {other / n:.2f} | '
              f'{", ".join(f"{k} {v}" for k, v in fates.most_common())} |', flush=True)
    total = collections.Counter(r['outcome'] for r in rows)
    print(f'{len(rows)} pours in {time.monotonic() - t0:.0f} s: '
          + ', '.join(f'{k} {v / len(rows):.2f}' for k, v in total.most_common()))
    if args.out:
        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'envelope.json').write_text(json.dumps(
            {'pour_point': point.tolist(), 'template_parameters': overrides, 'rows': rows},
            indent=1))
        from sct_learner.episode_log import EpisodeRecord
        from sct_learner.spills import plot_exits
        records = [EpisodeRecord(i, r['outcome'], 0.0, 0, r['outcome'] == 'spill', False, 0.0,
                                 extra={'balls': r['balls']}) for i, r in enumerate(rows)]
        print(f'figure: {plot_exits({"envelope": records}, out / "exits.png")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
