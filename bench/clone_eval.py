"""How the behaviour-cloned policy of a run from demonstrations acts before SAC moves it.

    python bench/clone_eval.py --seeds 0,1,2,3,4,5,6,7,8,9 --unsteadiness 0,0.1 \
        --out bench/results/clone_eval

For each run seed and stand-in unsteadiness: the run's demonstration set (``experiment
--demos 5``: the scripted stand-in on the run's demonstration scenes), a new SAC model as
training makes one, the start of a run from demonstrations (``training.add_demos``: the
transitions in the buffer, behaviour cloning, the critics' warm-up), then `--episodes` episodes
on the run's first scenes with the policy sampled as SAC samples it while the policy is held.
No gradient step is taken during the episodes, so this is what the held episodes of a run
would do with a policy that never changed.  Writes results.json (outcomes per seed) and
table.md, and prints the table.
"""
from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys
import tempfile


def evaluate(condition: str, seed: int, unsteadiness: float, demos: int, episodes: int) -> dict:
    import torch
    from sct_learner.config import SacConfig, TrainConfig
    from sct_learner.demos import scripted_demo_set
    from sct_learner.experiment import variant_backend
    from sct_learner.training import Run, add_demos, make_model
    from sct_sim.env import SctGymEnv

    sac = SacConfig()
    torch.set_num_threads(sac.torch_threads)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(condition=condition, seed=seed, runs_dir=tmp, run='clone',
                          tensorboard=False, progress=False)
        run = Run(cfg, sac)
        env = SctGymEnv(variant_backend(condition), first_episode=1)
        env.scene_seed = run.train.episode_seed
        model = make_model(env, run, resume=False)
        transitions, sources = scripted_demo_set(variant_backend(condition), seed, demos,
                                                 unsteadiness)
        add_demos(model, run, transitions, sources)
        info = json.loads((run.dir / 'demos.json').read_text())
    outcomes, steps = [], collections.Counter()
    for _ in range(episodes):
        obs, _ = env.reset()
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=False)
            obs, _, terminated, truncated, step_info = env.step(action)
            steps[step_info['state']] += 1
            done = terminated or truncated
        outcomes.append(step_info['outcome'])
    return {'outcomes': outcomes, 'steps_in_state': dict(steps),
            'demo_outcomes': [s['outcome'] for s in sources],
            'demo_transitions': len(transitions), 'bc_final_loss': info['bc_final_loss']}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--condition', default='sct-shaped')
    p.add_argument('--seeds', default='0,1,2,3,4')
    p.add_argument('--unsteadiness', default='0,0.1',
                   help='comma-separated unsteadiness values of the stand-in')
    p.add_argument('--demos', type=int, default=5)
    p.add_argument('--episodes', type=int, default=10)
    p.add_argument('--out', type=pathlib.Path)
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(',')]
    spreads = [float(u) for u in args.unsteadiness.split(',')]
    results = {'condition': args.condition, 'demos': args.demos, 'episodes': args.episodes,
               'command': ' '.join(['python', 'bench/clone_eval.py'] + (argv or sys.argv[1:])),
               'runs': {}}
    for u in spreads:
        for seed in seeds:
            r = evaluate(args.condition, seed, u, args.demos, args.episodes)
            results['runs'].setdefault(str(u), {})[str(seed)] = r
            print(f'unsteadiness {u} seed {seed}: {collections.Counter(r["outcomes"])}',
                  flush=True)
    lines = [f'| stand-in unsteadiness | successes of the cloned policy per seed '
             f'({args.episodes} episodes each; seeds {args.seeds}) | all seeds | outcomes | '
             f'demonstrations that succeeded |', '|---|---|---|---|---|']
    for u, per_seed in results['runs'].items():
        outs = [o for r in per_seed.values() for o in r['outcomes']]
        demo = [o for r in per_seed.values() for o in r['demo_outcomes']]
        counts = collections.Counter(outs)
        lines.append(f'| {u} | ' + ', '.join(str(r['outcomes'].count('success'))
                                             for r in per_seed.values())
                     + f' | {counts["success"]} of {len(outs)} ({counts["success"] / len(outs):.2f})'
                     + ' | ' + ', '.join(f'{k} {v}' for k, v in sorted(counts.items()))
                     + f' | {demo.count("success")} of {len(demo)} |')
    table = '\n'.join(lines) + '\n'
    print(table)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'results.json').write_text(json.dumps(results, indent=1))
        (args.out / 'table.md').write_text(table)
    return 0


if __name__ == '__main__':
    sys.exit(main())
