"""`ros2 run sct_learner experiment`: several conditions x seeds, results, Fig. 5 plot, table.

Each (condition, seed) is one training run under <out>/<condition>-s<seed>/.  The in-process
backend runs the sim and the engine library in a worker process per run (``--jobs`` of them at
once); the graph backend starts the ROS graph for each run (bringup) and trains through it.
Both use the same library code.

Runs resume: a run folder that holds an unfinished run is continued from its checkpoint and
episode log, a finished one (``result.json`` written at its end) is only read back, so an
interrupted experiment is continued by running the same command again.  A variant of the task
(``--template``, ``--template-param``, ``--reward-param``, ``--sim-param``) is written to
<out>/variant.json; an output folder holds one variant only.

Outputs in <out>/: results.json (per run and per condition), learning_curves.png (mean and one
standard deviation across seeds per condition), table.md (episodes to the success threshold,
spill and collision rates during learning, wall time).
"""
from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import multiprocessing
import os
import pathlib
import subprocess
import sys

import yaml

import numpy as np

from sct_learner.bringup import die_with_parent
from sct_learner.config import CONDITIONS, SacConfig, TrainConfig, merged
from sct_learner.episode_log import read_log
from sct_learner.plots import episodes_to_rate, plot_learning_curves


def key_values(items, option: str) -> dict:
    """{KEY: VALUE} of command-line items KEY=VALUE, each VALUE read as YAML; ValueError
    naming `option` and the item that is not one."""
    values = {}
    for item in items:
        key, sep, text = item.partition('=')
        if not sep or not key.strip():
            raise ValueError(f'{option} expects KEY=VALUE, got {item!r}')
        try:
            values[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f'{option} {item!r}: VALUE is not YAML ({exc})') from None
    return values


def key_values_or_exit(items, option: str) -> dict:
    """key_values for a command-line tool: a bad item ends the program with its message."""
    try:
        return key_values(items, option)
    except ValueError as exc:
        raise SystemExit(f'{pathlib.Path(sys.argv[0]).name}: {exc}') from None


def parse_args(argv):
    p = argparse.ArgumentParser(prog='ros2 run sct_learner experiment',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--conditions', default='sct-shaped,sct-sparse,shaped,sparse',
                   help='comma-separated conditions')
    p.add_argument('--seeds', default='0,1,2', help='comma-separated seeds')
    p.add_argument('--seeds-for', action='append', default=[], metavar='CONDITION=SEEDS',
                   help='other seeds for one condition (repeatable), e.g. shaped=0,1,2')
    p.add_argument('--episodes', type=int, default=150, help='episodes per run')
    p.add_argument('--backend', choices=('inprocess', 'graph'), default='inprocess')
    p.add_argument('--out', default='runs/experiment', help='output folder')
    p.add_argument('--threshold', type=float, default=0.9, help='success rate to reach')
    p.add_argument('--window', type=int, default=20, help='episodes in the rate window')
    p.add_argument('--stop', action='store_true',
                   help='stop a run once it reaches the threshold (shorter, curves end early)')
    p.add_argument('--learning-starts', type=int, default=None, help='SAC learning_starts')
    p.add_argument('--overlap', action='store_true',
                   help='train with the overlapped actor / learner split (SacConfig.overlap): '
                        'gradient steps in a learner thread (or process: --sac-param '
                        'learner=process), weights one round late')
    p.add_argument('--random-episodes', type=int, default=0, metavar='N',
                   help='also run N episodes per seed of a uniformly random policy through the '
                        'same task (no learning), the reference every learning result is '
                        'compared with; reported as "random_policy"')
    p.add_argument('--demos', type=int, default=0, metavar='N',
                   help='fill each run\'s replay buffer with N episodes of the scripted '
                        'stand-in for a person (the sim\'s scripted pour as 3-D SCT commands) '
                        'through the same template before learning starts (SCT conditions, '
                        'in process)')
    p.add_argument('--demo-unsteadiness', type=float, default=None, metavar='SD',
                   help='spread of the stand-in\'s inputs in those episodes (standard '
                        'deviation, in full inputs; default sct_learner.config.'
                        'DEMO_UNSTEADINESS, 0: the exact script)')
    p.add_argument('--resume', action='store_true',
                   help='accepted for compatibility: unfinished runs in --out always resume')
    p.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                   help='runs trained at the same time, each in its own process (in-process '
                        'backend; default: the number of cores)')
    p.add_argument('--template', default='', help='template name or path (default: the '
                   "condition's)")
    for kind in ('template', 'reward', 'sim', 'sac'):
        what = 'SAC setting (sct_learner.config.SacConfig)' if kind == 'sac' else \
            f'{kind} parameter'
        p.add_argument(f'--{kind}-param', action='append', default=[], metavar='KEY=VALUE',
                       help=f'override a {what} (repeatable; VALUE is YAML)')
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error(f'--jobs must be at least 1, got {args.jobs}')
    args.variant = {}
    for kind in ('template', 'reward', 'sim', 'sac'):
        try:
            values = key_values(getattr(args, f'{kind}_param'), f'--{kind}-param')
            if kind == 'sac':
                merged(SacConfig(), values, '--sac-param')
        except ValueError as exc:
            p.error(str(exc))
        if values:
            args.variant[f'{kind}_parameters'] = values
    if args.template:
        args.variant['template'] = args.template
    if args.demos < 0:
        p.error(f'--demos must be 0 or more, got {args.demos}')
    if args.demos:
        from sct_learner.config import DEMO_UNSTEADINESS
        args.variant['demos'] = args.demos
        unsteady = DEMO_UNSTEADINESS if args.demo_unsteadiness is None else args.demo_unsteadiness
        if not unsteady >= 0:
            p.error(f'--demo-unsteadiness must be 0 or more, got {args.demo_unsteadiness}')
        args.variant['demo_unsteadiness'] = unsteady
    elif args.demo_unsteadiness is not None:
        p.error('--demo-unsteadiness needs --demos')
    if args.demos:
        from sct_learner.training import check_demos_allowed
        try:
            check_demos_allowed(merged(SacConfig(overlap=args.overlap),
                                       args.variant.get('sac_parameters', {}), '--sac-param'))
        except ValueError as exc:
            p.error(str(exc))
    if args.variant and args.backend != 'inprocess':
        p.error('--template, --demos and the --*-param options need --backend inprocess')
    args.conditions = [c.strip() for c in args.conditions.split(',') if c.strip()]
    bad = [c for c in args.conditions if c not in CONDITIONS]
    if bad:
        p.error(f'unknown condition(s) {", ".join(bad)}; choose from {", ".join(CONDITIONS)}')
    from sct_core.rewards import uses_sct
    without_sct = [c for c in args.conditions if not uses_sct(c)]
    if args.demos and without_sct:
        p.error(f'--demos drives the pouring template: conditions '
                f'{", ".join(without_sct)} have none')
    def seed_list(text, option):
        try:
            return [int(s) for s in text.split(',') if s.strip()]
        except ValueError:
            p.error(f'{option} must be comma-separated integers, got {text!r}')

    args.seeds = seed_list(args.seeds, '--seeds')
    args.seeds_by = {c: args.seeds for c in args.conditions}
    for item in args.seeds_for:
        cond, sep, text = item.partition('=')
        if not sep or cond.strip() not in args.conditions:
            p.error(f'--seeds-for expects CONDITION=SEEDS with a condition of --conditions '
                    f'({", ".join(args.conditions)}), got {item!r}')
        args.seeds_by[cond.strip()] = seed_list(text, f'--seeds-for {cond.strip()}')
    return args


def run_inprocess(cfg: TrainConfig, sac: SacConfig, resume: bool, variant=None):
    from sct_sim.env import SctGymEnv
    from sct_learner.training import train

    demos = None
    if (variant or {}).get('demos'):
        from sct_learner.demos import scripted_demo_set
        # Sets made before the unsteadiness existed were driven by the exact script.
        demos = scripted_demo_set(variant_backend(cfg.condition, variant), cfg.seed,
                                  int(variant['demos']), variant.get('demo_unsteadiness', 0.0))

    def make_env(first):
        return SctGymEnv(variant_backend(cfg.condition, variant), first_episode=first)
    return train(make_env, cfg, sac, resume=resume, demos=demos).run_dir


def variant_backend(condition, variant=None):
    """The in-process backend of a condition with an experiment variant's overrides."""
    from sct_sim.env import InProcessBackend
    v = variant or {}
    return InProcessBackend(condition, template=v.get('template') or None,
                            sim_params=v.get('sim_parameters'),
                            template_parameters=v.get('template_parameters'),
                            reward_overrides=v.get('reward_parameters'))


def run_graph(cfg: TrainConfig, sac: SacConfig, resume: bool, variant=None):
    argv = [sys.executable, '-m', 'sct_learner.bringup', '--condition', cfg.condition,
            '--seed', str(cfg.seed), '--runs-dir', cfg.runs_dir, '--no-record']
    argv += ['--resume', cfg.run] if resume else ['--run', cfg.run]
    if sac.overlap:
        # bringup takes SAC settings from a learner file (its own --ros-args are not passed on).
        learner_file = pathlib.Path(cfg.runs_dir) / f'{cfg.run}.learner.yaml'
        learner_file.parent.mkdir(parents=True, exist_ok=True)
        learner_file.write_text(f'sac:\n  overlap: true\n  learner: {sac.learner}\n')
        argv += ['--config', str(learner_file)]
    argv += ['--', '--episodes', str(cfg.episodes), '--no-progress',
             '--stop-success-rate', str(cfg.stop_success_rate),
             '--learning-starts', str(sac.learning_starts)]
    done = subprocess.run(argv, env=dict(os.environ))
    if done.returncode != 0:
        raise RuntimeError(f'graph run {cfg.run} failed with exit code {done.returncode}')
    return pathlib.Path(cfg.runs_dir) / cfg.run


#: Episodes after which a run counts as "learned" for the late spill rate (DESIGN.md section 7).
LATE_AFTER = 100


def summarise(records, threshold, window) -> dict:
    outcomes = [r.outcome for r in records]
    n = max(1, len(outcomes))
    late = outcomes[LATE_AFTER:]
    return {'episodes': len(outcomes),
            'spill_rate_late': sum(o == 'spill' for o in late) / len(late) if late else None,
            'collisions': sum(o == 'collision' for o in outcomes),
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
             f'that never got there count as {budget}) | best / worst | reached | spill rate '
             f'| spill rate after episode {LATE_AFTER} (mean, worst seed) | collisions '
             f'(episodes, all seeds) | random policy: success / spill / collision | '
             f'wall time per run (s) |', '|---|---|---|---|---|---|---|---|---|---|']
    randoms = results.get('random_policy', {})
    for cond, runs in results['conditions'].items():
        seeds = list(runs.values())
        reach = [s['episodes_to_threshold'] or budget for s in seeds]
        m, sd = _mean_std(reach)
        sm, ssd = _mean_std([s['spill_rate'] for s in seeds])
        late = [s.get('spill_rate_late') for s in seeds if s.get('spill_rate_late') is not None]
        late_text = f'{np.mean(late):.3f}, {max(late):.3f}' if late else '-'
        collisions = sum(s.get('collisions', 0) for s in seeds)
        wm, wsd = _mean_std([s['wall_time'] for s in seeds])
        reached = sum(s['episodes_to_threshold'] is not None for s in seeds)
        rnd = list(randoms.get(cond, {}).values())
        if rnd:
            total = sum(r['episodes'] for r in rnd)
            rates = [sum(r[k] * r['episodes'] for r in rnd) / total
                     for k in ('success_rate', 'spill_rate', 'collision_rate')]
            rnd_text = ' / '.join(f'{x:.3f}' for x in rates) + f' ({total} episodes)'
        else:
            rnd_text = '-'
        lines.append(f'| {cond} | {len(seeds)} | {m:.0f} ± {sd:.0f} | {min(reach)} / '
                     f'{max(reach)} | {reached}/{len(seeds)} | {sm:.3f} ± {ssd:.3f} | '
                     f'{late_text} | {collisions} | {rnd_text} | {wm:.0f} ± {wsd:.0f} |')
    path.write_text('\n'.join(lines) + '\n')
    return path


RESULT_FILE = 'result.json'


def random_policy(condition, seed, episodes, variant=None) -> dict:
    """Outcomes of `episodes` episodes of uniformly random actions (numpy Generator `seed`)
    through the task of `condition` and the variant, on the scenes a run of that seed sees."""
    backend = variant_backend(condition, variant)
    rng = np.random.default_rng(seed)
    cfg = TrainConfig(condition=condition, seed=seed)
    outcomes, details, steps = [], [], 0
    for episode in range(1, episodes + 1):
        t = backend.reset(episode, cfg.episode_seed(episode))
        k = 0
        while not (t.terminated or t.truncated):
            t = backend.step(episode, k, rng.uniform(-1.0, 1.0, backend.n_inputs))
            k += 1
        steps += k
        outcomes.append(t.outcome)
        if t.outcome == 'collision':
            details.append(t.detail)
    n = max(1, len(outcomes))
    return {'episodes': len(outcomes), 'steps': steps,
            'success_rate': outcomes.count('success') / n,
            'spill_rate': outcomes.count('spill') / n,
            'collision_rate': outcomes.count('collision') / n,
            'timeout_rate': outcomes.count('timeout') / n,
            'collision_details': details}


def _run_one(backend, cfg, sac, variant, threshold, window):
    """Train (or continue, or read back) one run; returns its summary.  Runs in a worker."""
    run_dir = pathlib.Path(cfg.runs_dir) / cfg.run
    marker = run_dir / RESULT_FILE
    if marker.exists():
        done = json.loads(marker.read_text())
        if done.get('episodes_budget') == cfg.episodes:
            return done['summary']
    resume = (run_dir / 'episodes.jsonl').exists()
    runner = run_inprocess if backend == 'inprocess' else run_graph
    runner(cfg, sac, resume, variant)
    summary = summarise(read_log(run_dir / 'episodes.jsonl'), threshold, window)
    tmp = marker.with_name(marker.name + '.tmp')
    tmp.write_text(json.dumps({'episodes_budget': cfg.episodes, 'summary': summary}))
    os.replace(tmp, marker)
    return summary


def _check_variant(out: pathlib.Path, variant: dict):
    path = out / 'variant.json'
    if path.exists():
        saved = json.loads(path.read_text())
        if saved != variant:
            raise SystemExit(f'experiment: {out} holds runs of the variant {saved}, not '
                             f'{variant}: use another --out')
    else:
        path.write_text(json.dumps(variant, indent=1, sort_keys=True))


def planned_runs(args, out: pathlib.Path) -> list:
    """(condition, seed, TrainConfig, SacConfig) of every run the arguments ask for."""
    jobs = []
    for cond in args.conditions:
        for seed in args.seeds_by[cond]:
            cfg = TrainConfig(condition=cond, seed=seed, episodes=args.episodes,
                              runs_dir=str(out), run=f'{cond}-s{seed}', progress=False,
                              stop_window=args.window,
                              stop_success_rate=args.threshold if args.stop else 0.0)
            sac = merged(SacConfig(overlap=args.overlap),
                         args.variant.get('sac_parameters', {}), '--sac-param')
            if args.learning_starts is not None:
                sac = dataclasses.replace(sac, learning_starts=args.learning_starts)
            jobs.append((cond, seed, cfg, sac))
    return jobs


def main(argv=None):
    try:
        return _main(argv)
    except KeyboardInterrupt:
        # Every run checkpoints as it goes and the command resumes them: say so, no traceback.
        print('\nexperiment: interrupted; the runs keep their checkpoints: run the same command '
              'again to continue', file=sys.stderr, flush=True)
        return 130


def _main(argv):
    from rclpy.utilities import remove_ros_args
    args = parse_args(remove_ros_args(sys.argv if argv is None else argv)[1:])
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _check_variant(out, args.variant)
    results = {'backend': args.backend, 'episodes': args.episodes, 'threshold': args.threshold,
               'window': args.window, 'stop': args.stop, 'variant': args.variant,
               'conditions': {}}
    jobs = planned_runs(args, out)

    say = print

    def record(cond, seed, summary):
        results['conditions'].setdefault(cond, {})[str(seed)] = summary
        say(f'experiment: {cond} seed {seed}: episodes to {args.threshold}: '
              f'{summary["episodes_to_threshold"]}, spill {summary["spill_rate"]:.3f}, '
              f'collision {summary["collision_rate"]:.3f}, '
              f'{summary["wall_time"]:.0f} s')
        # Keep the file in the order of the command line whatever order runs finish in.
        ordered = {c: {str(s): results['conditions'][c][str(s)] for s in args.seeds_by[c]
                       if str(s) in results['conditions'].get(c, {})}
                   for c in args.conditions if c in results['conditions']}
        tmp = out / 'results.json.tmp'
        tmp.write_text(json.dumps(dict(results, conditions=ordered), indent=1))
        os.replace(tmp, out / 'results.json')

    if args.random_episodes:
        # Random-policy reference, one task per (condition, seed) in a worker pool; kept in
        # <out>/random_policy.json so a rerun of the command reuses it.
        cache_path = out / 'random_policy.json'
        cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
        todo = [(c, s) for c in args.conditions for s in args.seeds_by[c]
                if cache.get(c, {}).get(str(s), {}).get('episodes') != args.random_episodes]
        if todo:
            ctx = multiprocessing.get_context('spawn')
            with concurrent.futures.ProcessPoolExecutor(min(args.jobs, len(todo)),
                                                        mp_context=ctx) as pool:
                done = {key: pool.submit(random_policy, key[0], key[1], args.random_episodes,
                                         args.variant) for key in todo}
                for (cond, seed), future in done.items():
                    cache.setdefault(cond, {})[str(seed)] = future.result()
                    cache_path.write_text(json.dumps(cache, indent=1))
        results['random_policy'] = {c: {str(s): cache[c][str(s)] for s in args.seeds_by[c]}
                                    for c in args.conditions}
        for cond, per_seed in results['random_policy'].items():
            for seed, r in per_seed.items():
                print(f'experiment: random policy, {cond} seed {seed}: success '
                      f'{r["success_rate"]:.3f}, spill {r["spill_rate"]:.3f}, collision '
                      f'{r["collision_rate"]:.3f} ({r["episodes"]} episodes, {r["steps"]} '
                      'steps)', flush=True)

    # The graph backend starts a whole ROS graph per run: one at a time.
    workers = min(args.jobs, len(jobs)) if args.backend == 'inprocess' else 1
    print(f'experiment: {len(jobs)} run(s), {workers} at a time ({args.backend})', flush=True)
    from sct_learner.console import RunsProgress
    # (A graph run's bringup shows its own bar.)
    progress = RunsProgress([out / cfg.run for _, _, cfg, _ in jobs], args.episodes,
                            window=args.window, desc='experiment',
                            enabled=args.backend == 'inprocess')
    say = progress.write
    with progress:
        run_jobs(args, jobs, workers, record, say)
    results['conditions'] = {c: {str(s): results['conditions'][c][str(s)]
                                 for s in args.seeds_by[c]} for c in args.conditions}
    # With --stop a run that reached the threshold ends early: its curve holds its last rates.
    plot_learning_curves({c: [s['outcomes'] for s in runs.values()]
                          for c, runs in results['conditions'].items()},
                         out / 'learning_curves.png', window=args.window,
                         title=f'{args.backend} backend, seeds per condition: ' +
                         ', '.join(f'{c} {len(v)}' for c, v in args.seeds_by.items()),
                         hold_last=args.stop)
    write_table(results, out / 'table.md', args.threshold, args.episodes)
    print((out / 'table.md').read_text())
    print(f'experiment: runs        {out}/<condition>-s<seed>/ (episodes.jsonl, model.zip)\n'
          f'experiment: results     {out / "results.json"}, {out / "table.md"}\n'
          f'experiment: plots       {out / "learning_curves.png"}\n'
          f'experiment: TensorBoard tensorboard --logdir {out}', flush=True)
    return 0


def run_jobs(args, jobs, workers, record, say):
    """Train the runs, ``workers`` at a time; ``say`` prints a line above the progress bar."""
    if workers == 1:
        for cond, seed, cfg, sac in jobs:
            say(f'experiment: {cond} seed {seed} ({args.backend})')
            record(cond, seed, _run_one(args.backend, cfg, sac, args.variant, args.threshold,
                                        args.window))
    else:
        # 'spawn': every worker starts a fresh interpreter (torch, MuJoCo and DDS state are
        # not fork-safe), and one torch thread each, so the runs share the cores evenly.  The
        # workers die with this process: killed, it leaves no run training on its own (each
        # resumes from its checkpoint when the command is run again).
        ctx = multiprocessing.get_context('spawn')
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx,
                                                    initializer=die_with_parent,
                                                    initargs=(os.getpid(),)) as pool:
            futures = {pool.submit(_run_one, args.backend, cfg, sac, args.variant,
                                   args.threshold, args.window): (cond, seed)
                       for cond, seed, cfg, sac in jobs}
            failed = []
            for future in concurrent.futures.as_completed(futures):
                cond, seed = futures[future]
                try:
                    record(cond, seed, future.result())
                except Exception as exc:  # one failed run must not lose the others
                    failed.append(f'{cond} seed {seed}: {exc!r}')
                    say(f'experiment: {cond} seed {seed} failed: {exc!r}')
            if failed:
                raise SystemExit('experiment: runs failed (run the command again to retry '
                                 'them):\n  ' + '\n  '.join(failed))


if __name__ == '__main__':
    sys.exit(main())
