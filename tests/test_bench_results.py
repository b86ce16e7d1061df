"""Committed experiment results carry over to a fresh clone: bench/collect_results.py copies
every finished run's log and marker, and its --restore puts them back so that the
experiment's command, run again, trains only the runs still missing.  A run writes only into
its own folder."""
import json
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def experiment(out, *extra, tmp=None):
    env = dict(os.environ, **({'TMPDIR': str(tmp)} if tmp else {}))
    env.pop('TORCHINDUCTOR_CACHE_DIR', None)
    return subprocess.run(
        [sys.executable, '-m', 'sct_learner.experiment', '--conditions', 'sct-shaped',
         '--seeds', '0', '--episodes', '2', '--jobs', '1', '--out', str(out), *extra],
        capture_output=True, text=True, timeout=600, cwd=ROOT, env=env)


def test_restored_runs_are_not_trained_again(tmp_path):
    system_tmp = tmp_path / 'tmp'
    system_tmp.mkdir()
    first = experiment(tmp_path / 'runs', tmp=system_tmp)
    assert first.returncode == 0, first.stdout + first.stderr
    # A run writes only into its own folder (no SB3 logger or torch cache folder in TMPDIR).
    assert list(system_tmp.iterdir()) == []
    kept = tmp_path / 'results'
    collect = subprocess.run(
        [sys.executable, 'bench/collect_results.py', str(tmp_path / 'runs'), str(kept),
         '--command', 'test'], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert collect.returncode == 0, collect.stdout + collect.stderr
    for name in ('episodes.jsonl', 'config.yaml', 'result.json'):
        assert (kept / 'runs' / 'sct-shaped-s0' / name).exists(), name
    # The runs/ folder of a results folder is not ignored by git (the top-level one is).
    ignored = subprocess.run(['git', 'check-ignore', '-q', 'bench/results/x/runs/a/result.json'],
                             cwd=ROOT)
    assert ignored.returncode == 1

    again = tmp_path / 'fresh'
    restore = subprocess.run(
        [sys.executable, 'bench/collect_results.py', str(again), str(kept), '--restore'],
        capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert restore.returncode == 0, restore.stdout + restore.stderr
    assert 'sct-shaped-s0' in restore.stdout
    second = experiment(again)
    assert second.returncode == 0, second.stdout + second.stderr
    # Nothing was trained: no checkpoint or model, and the same figures as the first time.
    assert not (again / 'sct-shaped-s0' / 'checkpoints').exists()
    assert not (again / 'sct-shaped-s0' / 'model.zip').exists()
    before = json.loads((tmp_path / 'runs' / 'results.json').read_text())
    after = json.loads((again / 'results.json').read_text())
    assert after['conditions'] == before['conditions']

