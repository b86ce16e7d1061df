"""`ros2 run sct_learner experiment`: several conditions x seeds, results, Fig. 5 plot, table.

Each (condition, seed) is one training run under <out>/<condition>-s<seed>/.  The in-process
backend runs the sim and the engine library in this process; the graph backend starts the ROS
graph for each run (bringup) and trains through it.  Both use the same library code.

Outputs in <out>/: results.json (per run and per condition), learning_curves.png (mean and one
standard deviation across seeds per condition), table.md (episodes to the success threshold,
spill and collision rates during learning, wall time).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import subprocess
import sys

import numpy as np

from sct_learner.config import CONDITIONS, SacConfig, TrainConfig
from sct_learner.episode_log import read_log
from sct_learner.plots import episodes_to_rate, plot_learning_curves


def parse_args(argv):
    p = argparse.ArgumentParser(prog='ros2 run sct_learner experiment',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--conditions', default='sct-shaped,sct-sparse,shaped,sparse',
                   help='comma-separated conditions')
    p.add_argument('--seeds', default='0,1,2', help='comma-separated seeds')
    p.add_argument('--episodes', type=int, default=150, help='episodes per run')
    p.add_argument('--backend', choices=('inprocess', 'graph'), default='inprocess')
    p.add_argument('--out', default='runs/experiment', help='output folder')
    p.add_argument('--threshold', type=float, default=0.9, help='success rate to reach')
    p.add_argument('--window', type=int, default=20, help='episodes in the rate window')
    p.add_argument('--stop', action='store_true',
                   help='stop a run once it reaches the threshold (shorter, curves end early)')
    p.add_argument('--learning-starts', type=int, default=None, help='SAC learning_starts')
    p.add_argument('--resume', action='store_true', help='continue runs found in --out')
    args = p.parse_args(argv)
    args.conditions = [c.strip() for c in args.conditions.split(',') if c.strip()]
    bad = [c for c in args.conditions if c not in CONDITIONS]
    if bad:
        p.error(f'unknown condition(s) {", ".join(bad)}; choose from {", ".join(CONDITIONS)}')
    try:
        args.seeds = [int(s) for s in args.seeds.split(',') if s.strip()]
    except ValueError:
        p.error(f'--seeds must be comma-separated integers, got {args.seeds!r}')
    return args


def run_inprocess(cfg: TrainConfig, sac: SacConfig, resume: bool):
    from sct_learner.envs import InProcessBackend, SctGymEnv
    from sct_learner.training import train
    return train(lambda first: SctGymEnv(InProcessBackend(cfg.condition), first_episode=first),
                 cfg, sac, resume=resume).run_dir


def run_graph(cfg: TrainConfig, sac: SacConfig, resume: bool):
    argv = [sys.executable, '-m', 'sct_learner.bringup', '--condition', cfg.condition,
            '--seed', str(cfg.seed), '--runs-dir', cfg.runs_dir, '--no-record']
    argv += ['--resume', cfg.run] if resume else ['--run', cfg.run]
    argv += ['--', '--episodes', str(cfg.episodes), '--no-progress',
             '--stop-success-rate', str(cfg.stop_success_rate),
             '--learning-starts', str(sac.learning_starts)]
    done = subprocess.run(argv, env=dict(os.environ))
    if done.returncode != 0:
        raise RuntimeError(f'graph run {cfg.run} failed with exit code {done.returncode}')
    return pathlib.Path(cfg.runs_dir) / cfg.run


def summarise(records, threshold, window) -> dict:
    outcomes = [r.outcome for r in records]
    n = max(1, len(outcomes))
    return {'episodes': len(outcomes),
            'episodes_to_threshold': episodes_to_rate(outcomes, threshold, window),
            'spill_rate': sum(o == 'spill' for o in outcomes) / n,
            'collision_rate': sum(o == 'collision' for o in outcomes) / n,
            'final_success_rate': sum(o == 'success' for o in outcomes[-window:]) /
            max(1, len(outcomes[-window:])),
            'wall_time': records[-1].wall_time if records else 0.0,
            'steps': records[-1].steps_total if records else 0,
            'outcomes': outcomes}


def _mean_std(values):
    vals = [v for v in values if v is not None]
    if not vals:
        return None, None
    return float(np.mean(vals)), float(np.std(vals))


def write_table(results: dict, path: pathlib.Path, threshold: float, budget: int):
    lines = [f'| condition | seeds | episodes to {threshold:.2f} success (mean ± sd; runs '
             f'that never got there count as {budget}) | reached | spill rate | collision rate '
             f'| wall time (s) |', '|---|---|---|---|---|---|---|']
    for cond, runs in results['conditions'].items():
        seeds = list(runs.values())
        reach = [s['episodes_to_threshold'] or budget for s in seeds]
        m, sd = _mean_std(reach)
        sm, ssd = _mean_std([s['spill_rate'] for s in seeds])
        cm, csd = _mean_std([s['collision_rate'] for s in seeds])
        wm, wsd = _mean_std([s['wall_time'] for s in seeds])
        reached = sum(s['episodes_to_threshold'] is not None for s in seeds)
        lines.append(f'| {cond} | {len(seeds)} | {m:.0f} ± {sd:.0f} | {reached}/{len(seeds)} | '
                     f'{sm:.3f} ± {ssd:.3f} | {cm:.3f} ± {csd:.3f} | {wm:.0f} ± {wsd:.0f} |')
    path.write_text('\n'.join(lines) + '\n')
    return path


def main(argv=None):
    from rclpy.utilities import remove_ros_args
    args = parse_args(remove_ros_args(sys.argv if argv is None else argv)[1:])
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runner = run_inprocess if args.backend == 'inprocess' else run_graph
    results = {'backend': args.backend, 'episodes': args.episodes, 'threshold': args.threshold,
               'window': args.window, 'conditions': {}}
    for cond in args.conditions:
        for seed in args.seeds:
            cfg = TrainConfig(condition=cond, seed=seed, episodes=args.episodes,
                              runs_dir=str(out), run=f'{cond}-s{seed}', progress=False,
                              stop_window=args.window,
                              stop_success_rate=args.threshold if args.stop else 0.0)
            sac = SacConfig() if args.learning_starts is None else \
                dataclasses.replace(SacConfig(), learning_starts=args.learning_starts)
            resume = args.resume and (out / cfg.run / 'episodes.jsonl').exists()
            print(f'experiment: {cond} seed {seed} ({args.backend})', flush=True)
            run_dir = runner(cfg, sac, resume)
            summary = summarise(read_log(run_dir / 'episodes.jsonl'), args.threshold,
                                args.window)
            results['conditions'].setdefault(cond, {})[str(seed)] = summary
            print(f'experiment: {cond} seed {seed}: episodes to {args.threshold}: '
                  f'{summary["episodes_to_threshold"]}, spill {summary["spill_rate"]:.3f}, '
                  f'collision {summary["collision_rate"]:.3f}, '
                  f'{summary["wall_time"]:.0f} s', flush=True)
            (out / 'results.json').write_text(json.dumps(results, indent=1))
    plot_learning_curves({c: [s['outcomes'] for s in runs.values()]
                          for c, runs in results['conditions'].items()},
                         out / 'learning_curves.png', window=args.window,
                         title=f'{args.backend} backend, {len(args.seeds)} seed(s)')
    write_table(results, out / 'table.md', args.threshold, args.episodes)
    print((out / 'table.md').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
