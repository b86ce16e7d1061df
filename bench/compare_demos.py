"""Per seed: episodes to the success threshold with demonstrations against without.

    python bench/compare_demos.py bench/results/demos/results.json \
        --without sct-shaped=bench/results/fig5/results.json \
        --without sct-sparse=/path/to/runs/bench/fig5 --out bench/results/demos/comparison.md

`--without CONDITION=PATH`: the runs without demonstrations of that condition, either an
experiment's results.json or its --out folder (then every <condition>-s<seed>/episodes.jsonl is
read, finished or not: a run that has not got there, finished or still under way, counts as
"not in N episodes").  The
threshold and window are those of the demonstration experiment.  Prints and writes a Markdown
table; "at most half" is the issue's target (with demos <= half of without, per seed and in the
mean).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'ros2_ws/src/sct_learner'))

from sct_learner.plots import episodes_to_rate  # noqa: E402


def outcomes_without(path: pathlib.Path, condition: str) -> dict:
    """{seed: outcomes} of the runs without demonstrations."""
    if path.is_file():
        runs = json.loads(path.read_text())['conditions'].get(condition, {})
        return {int(s): r['outcomes'] for s, r in runs.items()}
    out = {}
    for log in sorted(path.glob(f'{condition}-s*/episodes.jsonl')):
        seed = int(log.parent.name.rsplit('-s', 1)[1])
        out[seed] = [json.loads(line)['outcome'] for line in log.read_text().splitlines()
                     if line.strip()]
    return out


def mean_line(cond: str, pairs: list) -> str:
    """The issue's measure for one condition: mean episodes to the threshold with and without
    demonstrations over the seeds that have both; a run that did not get there counts as its
    length, and the mean is then a lower bound ('at least')."""
    with_ = [r if r is not None else n for r, _, n, _ in pairs]
    without = [b if b is not None else n for _, b, _, n in pairs]
    low_with = '' if all(r is not None for r, *_ in pairs) else 'at least '
    low_without = '' if all(b is not None for _, b, *_ in pairs) else 'at least '
    mw, mo = sum(with_) / len(with_), sum(without) / len(without)
    if low_with and low_without:
        ratio = 'unknown'
    else:
        ratio = f'{"at least " if low_with else "at most " if low_without else ""}{mw / mo:.2f}'
    return (f'- {cond}, {len(pairs)} seeds: mean episodes to the threshold with '
            f'demonstrations {low_with}{mw:.1f}, without {low_without}{mo:.1f}; ratio {ratio} '
            f'(goal <= 0.5)')


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('results', type=pathlib.Path, help='results.json of the demo experiment')
    p.add_argument('--without', action='append', default=[], metavar='CONDITION=PATH')
    p.add_argument('--out', type=pathlib.Path)
    args = p.parse_args(argv)
    res = json.loads(args.results.read_text())
    threshold, window, budget = res['threshold'], res['window'], res['episodes']
    demos = res.get('variant', {}).get('demos', 0)
    without = {}
    for item in args.without:
        cond, sep, path = item.partition('=')
        if not sep:
            p.error(f'--without expects CONDITION=PATH, got {item!r}')
        without[cond] = outcomes_without(pathlib.Path(path), cond)
    lines = [f'| condition | seed | with {demos} demonstrations: episodes to {threshold:.2f} '
             f'(budget {budget}) | successes in the first {budget} | collisions | without: '
             f'episodes to {threshold:.2f} | without: successes in the first {budget} | at most '
             f'half |', '|---|---|---|---|---|---|---|---|']
    means = []
    for cond, runs in res['conditions'].items():
        pairs = []
        for seed, r in runs.items():
            o = r['outcomes']
            reached = episodes_to_rate(o, threshold, window)
            base = without.get(cond, {}).get(int(seed))
            if base is None:
                base_text, base_succ, half = '-', '-', '-'
            else:
                b = episodes_to_rate(base, threshold, window)
                pairs.append((reached, b, len(o), len(base)))
                base_text = str(b) if b is not None else f'not in {len(base)} episodes'
                base_succ = str(base[:budget].count('success'))
                if reached is None:
                    # not reached within the budget: a miss only if the budget was enough
                    limit = b / 2 if b is not None else None
                    half = 'no' if limit is not None and len(o) >= limit else 'not known'
                elif b is None:
                    half = 'yes' if reached <= len(base) / 2 else 'unknown'
                else:
                    half = 'yes' if reached <= b / 2 else 'no'
            lines.append(f'| {cond} | {seed} | {reached if reached is not None else "not reached"}'
                         f' | {o[:budget].count("success")} | {o.count("collision")} | '
                         f'{base_text} | {base_succ} | {half} |')
        if pairs:
            means.append(mean_line(cond, pairs))
    text = '\n'.join(lines + [''] + means) + '\n'
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == '__main__':
    main()
