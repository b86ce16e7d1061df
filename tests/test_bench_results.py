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
    # Another experiment of the folder (here another seed) rewrites its results.json with its
    # own runs only: the collection still counts every finished run.
    other = experiment(tmp_path / 'runs', '--seeds', '1')
    assert other.returncode == 0, other.stdout + other.stderr
    assert list(json.loads((tmp_path / 'runs' / 'results.json').read_text())[
        'conditions']['sct-shaped']) == ['1']
    kept = tmp_path / 'results'
    collect = subprocess.run(
        [sys.executable, 'bench/collect_results.py', str(tmp_path / 'runs'), str(kept),
         '--command', 'test'], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert collect.returncode == 0, collect.stdout + collect.stderr
    for seed in (0, 1):
        for name in ('episodes.jsonl', 'config.yaml', 'result.json'):
            assert (kept / 'runs' / f'sct-shaped-s{seed}' / name).exists(), name
    collected = json.loads((kept / 'results.json').read_text())
    assert list(collected['conditions']['sct-shaped']) == ['0', '1']
    assert '2 seeds' in (kept / 'summary.md').read_text()
    # The runs/ folder of a results folder is not ignored by git (the top-level one is).
    ignored = subprocess.run(['git', 'check-ignore', '-q', 'bench/results/x/runs/a/result.json'],
                             cwd=ROOT)
    assert ignored.returncode == 1

    again = tmp_path / 'fresh'
    restore = subprocess.run(
        [sys.executable, 'bench/collect_results.py', str(again), str(kept), '--restore'],
        capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert restore.returncode == 0, restore.stdout + restore.stderr
    assert 'sct-shaped-s0' in restore.stdout and 'sct-shaped-s1' in restore.stdout
    second = experiment(again, '--seeds', '0,1')
    assert second.returncode == 0, second.stdout + second.stderr
    # Nothing was trained: no checkpoint or model, and the same figures as the first time.
    for seed in (0, 1):
        assert not (again / f'sct-shaped-s{seed}' / 'checkpoints').exists()
        assert not (again / f'sct-shaped-s{seed}' / 'model.zip').exists()
    after = json.loads((again / 'results.json').read_text())
    assert after['conditions'] == collected['conditions']


def test_demo_comparison_gives_the_mean_ratio_and_says_when_it_is_a_bound():
    sys.path.insert(0, str(ROOT / 'bench'))
    from compare_demos import mean_line
    # (with, without, episodes run with, episodes run without); None: never reached
    line = mean_line('sct-shaped', [(30, 70, 30, 300), (40, 80, 40, 300)])
    assert 'with demonstrations 35.0, without 75.0; ratio 0.47' in line
    line = mean_line('sct-sparse', [(100, None, 100, 700)])
    assert 'without at least 700.0; ratio at most 0.14' in line
    line = mean_line('sct-sparse', [(None, 300, 150, 300)])
    assert 'with demonstrations at least 150.0' in line and 'ratio at least 0.50' in line
    assert 'ratio unknown' in mean_line('x', [(None, None, 150, 700)])


def test_runs_of_several_experiments_give_one_table_with_each_conditions_variant(tmp_path):
    shaped = experiment(tmp_path / 'shaped')
    assert shaped.returncode == 0, shaped.stdout + shaped.stderr
    sparse = experiment(tmp_path / 'sparse', '--conditions', 'sct-sparse',
                        '--reward-param', 'action_weights=[0,0,0]')
    assert sparse.returncode == 0, sparse.stdout + sparse.stderr
    kept = tmp_path / 'both'

    def collect(*args):
        return subprocess.run([sys.executable, 'bench/collect_results.py', *map(str, args)],
                              capture_output=True, text=True, timeout=300, cwd=ROOT)
    done = collect(tmp_path / 'shaped', tmp_path / 'sparse', kept)
    assert done.returncode == 0, done.stdout + done.stderr
    collected = json.loads((kept / 'results.json').read_text())
    assert list(collected['conditions']) == ['sct-shaped', 'sct-sparse']
    variants = json.loads((kept / 'variants.json').read_text())
    assert variants['sct-sparse']['reward_parameters'] == {'action_weights': [0, 0, 0]}
    assert 'reward_parameters' not in variants['sct-shaped'] or \
        not variants['sct-shaped']['reward_parameters']
    table = (kept / 'table.md').read_text()
    assert '| sct-shaped | 1 |' in table and '| sct-sparse | 1 |' in table
    for run in ('sct-shaped-s0', 'sct-sparse-s0'):
        assert (kept / 'runs' / run / 'episodes.jsonl').exists(), run
    # One condition from two folders would mix variants in one row; a merged folder does not
    # go back into one experiment folder.
    twice = collect(tmp_path / 'shaped', tmp_path / 'shaped', tmp_path / 'twice')
    assert twice.returncode != 0 and 'sct-shaped runs are in both' in twice.stderr
    back = collect(tmp_path / 'again', kept, '--restore')
    assert back.returncode != 0 and 'restore each from its own results folder' in back.stderr
