"""Fault suite: kill or interrupt one node of a training graph mid-episode, then --resume.

    python tools/faults.py --tries 20          # victims and signals drawn in turn
    python tools/faults.py --tries 4 --victims train,engine --signals KILL

Each try starts `bringup` (engine, lock-step sim, recorder, learner) for a short run with a
checkpoint after every episode, sends SIGKILL or SIGINT to one node (train, engine, sim or
record) at a random moment of an episode, lets bringup stop the graph, then continues the run
with `bringup --resume` to its episode budget.  It checks:

* no completed episode lost: every episode logged before the fault is in the final log,
  unchanged;
* no duplicate: the log holds episodes 1..N exactly once each;
* buffer = log: the replay buffer of the final checkpoint holds as many transitions as the
  log's episodes have steps;
* bag = log: each logged episode's actions are in the bags of the run (the one where it
  ended), as many as its length, and its last status is terminal;
* every process exits 0 on SIGINT: the resumed session's bringup reports no node exiting
  otherwise, and a node sent SIGINT exits 0.

Prints one line per try and a summary; exits 1 unless every try passed.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import pathlib
import pickle
import random
import re
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from rlsct_testing import child_processes, executable  # noqa: E402

VICTIMS = {'train': 'lib/sct_learner/train', 'engine': 'lib/sct_core/sct_engine',
           'sim': 'lib/sct_sim/sim', 'record': 'lib/sct_learner/record'}
SIGNALS = {'KILL': signal.SIGKILL, 'INT': signal.SIGINT}
#: Learner settings of every try (bringup passes train only plain arguments).
TRAIN_CONFIG = '''train:
  checkpoint_every: 1
  tensorboard: false
  step_timeout: 5.0
sac:
  buffer_size: 20000
  learning_starts: 100000
'''


def _pids_of(parent: int) -> dict:
    """{victim: pid} of bringup's children, found by their executables."""
    out = {}
    for pid, cmd in child_processes(parent):
        for name, tail in VICTIMS.items():
            if any(part.endswith(tail) for part in cmd):
                out[name] = pid
    return out


#: How bringup reports a node that did not exit 0 ('bringup: <label> ...', bringup.exit_text).
BAD_EXIT = r'(?:exited with code [1-9]\d*|was killed by \S+)'


def _bringup(args, log):
    return subprocess.Popen([str(executable('sct_learner', 'bringup')), *args], stdout=log,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)


def _log_lines(path):
    return path.read_text().splitlines() if path.exists() else []


def _bag_episodes(bags_dir, run):
    """{episode: (actions, terminal)} per bag of the run, the bag where the episode ended."""
    from sct_learner.bags import iter_decoded
    found = {}
    for bag in sorted(pathlib.Path(bags_dir).glob(f'{run}*')):
        actions = collections.Counter()
        terminal = set()
        for topic, _, msg in iter_decoded(bag, ['/sct/action', '/sct/status']):
            if topic == '/sct/action':
                actions[msg.episode] += 1
            elif msg.terminated or msg.truncated:
                terminal.add(msg.episode)
        for ep in terminal:
            found[ep] = actions[ep]
    return found


def one_try(victim: str, sig: str, episodes: int, rng: random.Random, workdir: pathlib.Path,
            index: int) -> list[str]:
    """Problems found in one try (empty: it passed)."""
    run = f'fault{index}'
    runs, bags = workdir / 'runs', workdir / 'bags'
    common = ['--runs-dir', str(runs), '--bags-dir', str(bags), '--seed', str(index)]
    problems = []
    log_path = runs / run / 'episodes.jsonl'
    config = workdir / 'train.yaml'
    config.write_text(TRAIN_CONFIG)
    train_args = ['--no-progress', '--config', str(config)]
    with open(workdir / f'{run}.first.log', 'wb') as log:
        first = _bringup(['--run', run, *common, '--', '--episodes', str(episodes),
                          *train_args], log)
        # The fault: in episode 1 or 2, at a random step.
        deadline = time.monotonic() + 180
        target_episode = rng.choice([1, 2])
        # Training has begun (the run folder is written when the first episode starts) ...
        while not (runs / run / 'config.yaml').exists() and time.monotonic() < deadline \
                and first.poll() is None:
            time.sleep(0.1)
        # ... and reached the episode of the fault.
        while len(_log_lines(log_path)) < target_episode - 1 and time.monotonic() < deadline \
                and first.poll() is None:
            time.sleep(0.1)
        time.sleep(rng.uniform(0.2, 2.5))
        before = _log_lines(log_path)
        pid = _pids_of(first.pid).get(victim)
        if pid is None:
            problems.append(f'{victim} not found running')
        else:
            os.kill(pid, SIGNALS[sig])
        try:
            first.wait(120)
        except subprocess.TimeoutExpired:
            os.killpg(first.pid, signal.SIGKILL)
            problems.append('bringup did not stop after the fault')
            first.wait(5)
    out = (workdir / f'{run}.first.log').read_text(errors='replace')
    if sig == 'INT' and re.search(rf'bringup: {victim} {BAD_EXIT}', out):
        problems.append(f'{victim} did not exit 0 on SIGINT')
    if not (runs / run).exists():
        return problems + ['no run folder after the fault']
    with open(workdir / f'{run}.resume.log', 'wb') as log:
        second = _bringup(['--resume', run, *common, '--', '--episodes', str(episodes),
                           *train_args], log)
        try:
            code = second.wait(600)
        except subprocess.TimeoutExpired:
            os.killpg(second.pid, signal.SIGKILL)
            second.wait(5)
            code = 'timeout'
    out = (workdir / f'{run}.resume.log').read_text(errors='replace')
    if code != 0:
        problems.append(f'resumed bringup exited {code}')
    bad_exit = rf'bringup: \S+ {BAD_EXIT}'
    if re.search(bad_exit, out):
        problems.append('a node of the resumed session did not exit 0: ' + ', '.join(
            m.group(0) for m in re.finditer(bad_exit, out)))
    after = _log_lines(log_path)
    records = [json.loads(line) for line in after]
    ids = [r['episode'] for r in records]
    if ids != list(range(1, episodes + 1)):
        problems.append(f'log episodes {ids}, expected 1..{episodes} once each')
    if after[:len(before)] != before:
        problems.append('an episode logged before the fault changed or vanished')
    buffer = runs / run / 'checkpoints' / 'replay_buffer.pkl'
    with open(buffer, 'rb') as f:
        stored = pickle.load(f).size()
    steps = sum(r['length'] for r in records)
    if stored != steps:
        problems.append(f'replay buffer {stored} transitions, log {steps} steps')
    in_bags = _bag_episodes(bags, run)
    for r in records:
        if in_bags.get(r['episode']) != r['length']:
            problems.append(f'episode {r["episode"]}: {in_bags.get(r["episode"])} actions in '
                            f'the bags, {r["length"]} logged')
    return problems


def main(argv=None):
    p = argparse.ArgumentParser(prog='python tools/faults.py', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--tries', type=int, default=8)
    p.add_argument('--episodes', type=int, default=3)
    p.add_argument('--victims', default=','.join(VICTIMS))
    p.add_argument('--signals', default='KILL,INT')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--keep', help='folder to keep the runs, bags and logs in')
    args = p.parse_args(argv)
    victims, sigs = args.victims.split(','), args.signals.split(',')
    rng = random.Random(args.seed)
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        workdir = pathlib.Path(args.keep or tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        for i in range(args.tries):
            victim, sig = victims[i % len(victims)], sigs[(i // len(victims)) % len(sigs)]
            started = time.monotonic()
            problems = one_try(victim, sig, args.episodes, rng, workdir, i)
            failed += bool(problems)
            print(f'try {i + 1}: SIG{sig} {victim}: '
                  f'{"ok" if not problems else "; ".join(problems)} '
                  f'({time.monotonic() - started:.0f} s)', flush=True)
    print(f'fault suite: {args.tries - failed} of {args.tries} tries passed')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
