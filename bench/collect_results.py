"""Copy what an experiment measured into bench/results/ (the figures READMEs quote).

    python bench/collect_results.py runs/bench/sct-shaped bench/results/safe-exploration \
        --command "python -m sct_learner.experiment ..."
    python bench/collect_results.py runs/bench/fig5 bench/results/fig5 --restore
    python bench/collect_results.py runs/a runs/b bench/results/a-and-b

Copies the experiment's results.json, table.md, learning_curves.png, variant.json and
random_policy.json, each run's episodes.jsonl, config.yaml and result.json (not the checkpoints
or models: they are large and can be made again), writes the spill report of all runs
(`analyze --spills --summary`: spills.txt, spills.png), a summary of the figures the issue
asks for (summary.md) and the command, the machine and the date (COMMAND.md).

Several sources (experiments of different conditions, each with its own variant: the four
conditions in one changed scene, where only the SCT conditions take template parameters) give
one table and one figure of all their conditions; each source's variant is kept per condition
(variants.json), and such a folder is not restored (restore each source from its own results
folder).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import shutil
import subprocess
import sys

import numpy as np
from sct_learner.experiment import RESULT_FILE

COPIED = ('table.md', 'learning_curves.png', 'variant.json', 'random_policy.json')
#: What is kept of each run (its marker last: a run counts as finished once that is there).
RUN_FILES = ('episodes.jsonl', 'config.yaml', 'demos.json', RESULT_FILE)


def machine() -> str:
    cpu = platform.processor() or ''
    try:
        for line in pathlib.Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return f'{os.cpu_count()} cores, {cpu}, {platform.system()} {platform.release()}'


def summary(results: dict) -> list[str]:
    lines = []
    threshold = results['threshold']
    for cond, runs in results['conditions'].items():
        reach = {s: r['episodes_to_threshold'] for s, r in runs.items()}
        got = [v for v in reach.values() if v is not None]
        late = {s: r.get('spill_rate_late') for s, r in runs.items()}
        collisions = sum(r.get('collisions', 0) for r in runs.values())
        episodes = sum(r['episodes'] for r in runs.values())
        lines.append(f'## {cond}: {len(runs)} seeds, {episodes} episodes')
        lines.append(f'- reached {threshold} over the {results["window"]}-episode window: '
                     f'{len(got)}/{len(runs)} seeds')
        if got:
            lines.append(f'- episode where it did: mean {np.mean(got):.1f}, best {min(got)}, '
                         f'worst {max(got)} (per seed: '
                         + ', '.join(f'{s}: {v}' for s, v in reach.items()) + ')')
        lines.append(f'- collisions: {collisions} in {episodes} episodes')
        vals = [v for v in late.values() if v is not None]
        if vals:
            lines.append(f'- spill rate over episodes 101-{results["episodes"]}: mean '
                         f'{np.mean(vals):.3f}, worst seed {max(vals):.3f} (per seed: '
                         + ', '.join(f'{s}: {v:.3f}' for s, v in late.items()
                                     if v is not None) + ')')
        rnd = results.get('random_policy', {}).get(cond)
        if rnd:
            n = sum(r['episodes'] for r in rnd.values())
            rate = {k: sum(r[k] * r['episodes'] for r in rnd.values()) / n
                    for k in ('success_rate', 'spill_rate', 'collision_rate')}
            lines.append(f'- uniformly random policy through the same task, {n} episodes: '
                         f'success {rate["success_rate"]:.3f}, spill {rate["spill_rate"]:.3f}, '
                         f'collision {rate["collision_rate"]:.3f}')
    return lines


def finished_runs(src: pathlib.Path) -> dict:
    """The experiment's results.json with every finished run of the folder in it: a run's
    result.json marker (of the experiment's episode budget) counts even where results.json
    lacks it, as when two experiments of disjoint conditions share the folder.  Conditions in
    the order of config.CONDITIONS, seeds in numeric order; the random-policy figures from the
    folder's cache."""
    from sct_learner.config import CONDITIONS
    if not (src / 'results.json').exists():
        raise SystemExit(f'collect_results: {src} has no results.json: no run of it has '
                         f'finished yet (the experiment writes it as the first run ends)')
    results = json.loads((src / 'results.json').read_text())
    runs = {c: dict(r) for c, r in results['conditions'].items()}
    for marker in src.glob(f'*-s*/{RESULT_FILE}'):
        cond, _, seed = marker.parent.name.rpartition('-s')
        done = json.loads(marker.read_text())
        if cond in CONDITIONS and done.get('episodes_budget') == results['episodes']:
            runs.setdefault(cond, {})[seed] = done['summary']
    results['conditions'] = {c: {s: runs[c][s] for s in sorted(runs[c], key=int)}
                             for c in CONDITIONS if c in runs}
    cache = src / 'random_policy.json'
    if cache.exists():
        cached = json.loads(cache.read_text())
        results['random_policy'] = {c: {s: cached[c][s] for s in results['conditions'][c]
                                        if s in cached.get(c, {})}
                                    for c in results['conditions'] if c in cached}
    return results


def merged_runs(sources: list) -> dict:
    """finished_runs of several experiment folders as one results dict, with each condition's
    variant under 'variants' ({condition: variant.json of its folder}).  A condition comes from
    one folder only, and all folders share the episode budget, threshold, window and --stop."""
    from sct_learner.config import CONDITIONS
    merged, variants, origin = None, {}, {}
    for src in sources:
        results = finished_runs(src)
        variant = json.loads((src / 'variant.json').read_text()) \
            if (src / 'variant.json').exists() else {}
        if merged is None:
            merged = dict(results, conditions={}, random_policy={})
            merged.pop('variant', None)
        for key in ('episodes', 'threshold', 'window', 'stop'):
            if results.get(key) != merged.get(key):
                raise SystemExit(f'collect_results: {src} ran with {key} {results.get(key)!r}, '
                                 f'{sources[0]} with {merged.get(key)!r}: their runs do not '
                                 f'share one table')
        for cond, runs in results['conditions'].items():
            if cond in origin:
                raise SystemExit(f'collect_results: {cond} runs are in both {origin[cond]} and '
                                 f'{src}: give each condition from one folder')
            origin[cond] = src
            merged['conditions'][cond] = runs
            variants[cond] = variant
            if cond in results.get('random_policy', {}):
                merged['random_policy'][cond] = results['random_policy'][cond]
    merged['conditions'] = {c: merged['conditions'][c] for c in CONDITIONS
                            if c in merged['conditions']}
    merged['variants'] = variants
    return merged


def restore(results_dir: pathlib.Path, out: pathlib.Path) -> list[str]:
    """Put the finished runs of committed results back into an experiment's --out folder, so
    that running the experiment's command again (e.g. on a fresh clone) skips them and trains
    only the runs still missing.  A finished run is one results.json counts; its result.json
    marker comes from its committed copy or, where none was committed, from its summary in
    results.json.  Returns the restored runs' names."""
    if (results_dir / 'variants.json').exists():
        raise SystemExit(f'collect_results: {results_dir} holds the runs of several experiments '
                         f'(variants.json): restore each from its own results folder')
    results = json.loads((results_dir / 'results.json').read_text())
    out.mkdir(parents=True, exist_ok=True)
    variant = results_dir / 'variant.json'
    if variant.exists():
        if (out / 'variant.json').exists() and \
                json.loads((out / 'variant.json').read_text()) != json.loads(variant.read_text()):
            raise SystemExit(f'collect_results: {out} holds runs of another variant than '
                             f'{results_dir}: restore into a new folder')
        shutil.copy2(variant, out / 'variant.json')
    cached = results_dir / 'random_policy.json'
    if cached.exists():
        cache = json.loads((out / 'random_policy.json').read_text()) \
            if (out / 'random_policy.json').exists() else {}
        for cond, per_seed in json.loads(cached.read_text()).items():
            for seed, r in per_seed.items():
                cache.setdefault(cond, {}).setdefault(seed, r)
        (out / 'random_policy.json').write_text(json.dumps(cache, indent=1))
    restored = []
    for cond, runs in results['conditions'].items():
        for seed, summary in runs.items():
            name = f'{cond}-s{seed}'
            run, kept = out / name, results_dir / 'runs' / name
            if (run / RESULT_FILE).exists():
                continue
            run.mkdir(parents=True, exist_ok=True)
            for f in RUN_FILES:
                if (kept / f).exists():
                    shutil.copy2(kept / f, run / f)
            if not (run / RESULT_FILE).exists():
                (run / RESULT_FILE).write_text(json.dumps(
                    {'episodes_budget': results['episodes'], 'summary': summary}))
            restored.append(name)
    return restored


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('source', type=pathlib.Path, nargs='+',
                   help='the experiment --out folder (several: one table of all their '
                        'conditions)')
    p.add_argument('dest', type=pathlib.Path, help='folder under bench/results/')
    p.add_argument('--command', default='', help='the command that made the results')
    p.add_argument('--restore', action='store_true',
                   help='the other way round: put the finished runs of the results in DEST back '
                        'into the experiment folder SOURCE, so that the experiment goes on with '
                        'the runs still missing')
    args = p.parse_args(argv)
    sources, dst = args.source, args.dest
    if args.restore:
        if len(sources) != 1:
            p.error('--restore takes one experiment folder')
        names = restore(dst, sources[0])
        print(f'collect_results: {len(names)} finished run(s) restored into {sources[0]}: '
              + (', '.join(names) or 'none'))
        return 0
    dst.mkdir(parents=True, exist_ok=True)
    if len(sources) == 1:
        results = finished_runs(sources[0])
        for name in COPIED:
            if (sources[0] / name).exists():
                shutil.copy2(sources[0] / name, dst / name)
    else:
        results = merged_runs(sources)
        (dst / 'variants.json').write_text(json.dumps(results['variants'], indent=1,
                                                      sort_keys=True))
        (dst / 'random_policy.json').write_text(json.dumps(results['random_policy'], indent=1))
    (dst / 'results.json').write_text(json.dumps(results, indent=1))
    # The table and the curves again from results.json, which the experiment rewrites as each
    # run finishes: an experiment still under way (or stopped, to go on later) gives the
    # figures of its finished runs.
    from sct_learner.experiment import write_table
    from sct_learner.plots import plot_learning_curves
    write_table(results, dst / 'table.md', results['threshold'], results['episodes'])
    plot_learning_curves({c: [r['outcomes'] for r in runs.values()]
                          for c, runs in results['conditions'].items()},
                         dst / 'learning_curves.png', window=results['window'],
                         title='seeds per condition: ' + ', '.join(
                             f'{c} {len(r)}' for c, r in results['conditions'].items()),
                         hold_last=bool(results.get('stop')))
    runs = []
    for run in sorted(d for src in sources for d in src.iterdir()
                      if (d / 'episodes.jsonl').exists()):
        (dst / 'runs' / run.name).mkdir(parents=True, exist_ok=True)
        for name in RUN_FILES:
            if (run / name).exists():
                shutil.copy2(run / name, dst / 'runs' / run.name / name)
        runs.append(str(run))
    spills = subprocess.run([sys.executable, '-m', 'sct_learner.bags.analyze', '--spills',
                             '--summary', '-o', str(dst), *runs],
                            capture_output=True, text=True)
    (dst / 'spills.txt').write_text(spills.stdout + spills.stderr)
    done = {f'{c}-s{seed}' for c, r in results['conditions'].items() for seed in r}
    running = [f'{pathlib.Path(r).name} '
               f'({(pathlib.Path(r) / "episodes.jsonl").read_text().count(chr(10))} episodes so far)'
               for r in runs if pathlib.Path(r).name not in done]
    lines = summary(results)
    if running:
        lines.append('')
        lines.append('Not finished (their episode logs are copied, not counted above): '
                     + ', '.join(running))
    (dst / 'summary.md').write_text('\n'.join(lines) + '\n')
    (dst / 'COMMAND.md').write_text(
        f'Made on {datetime.date.today().isoformat()} on {machine()} with\n\n'
        f'    {args.command or "(command not given)"}\n\n'
        f'then `python bench/collect_results.py {" ".join(map(str, sources))} {dst}`.\n')
    print((dst / 'summary.md').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
