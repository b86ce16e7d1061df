"""Learner library without ROS: settings, episode log and resume, learning-curve figures."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rlsct_testing import child_processes, process_alive, wait_for

from sct_learner.config import SacConfig, TrainConfig, from_mapping, load_yaml, merged
from sct_learner.episode_log import EpisodeLog, EpisodeRecord, read_log
from sct_learner.plots import episodes_to_rate, mean_std, plot_learning_curves, rolling_rate


def test_sac_defaults_are_the_papers():
    kw = SacConfig().sb3_kwargs('sct-shaped')
    assert (kw['buffer_size'], kw['gamma'], kw['tau'], kw['train_freq'], kw['gradient_steps'],
            kw['learning_starts'], kw['batch_size']) == (1_000_000, 0.95, 0.02, 8, 8, 1000, 256)
    assert kw['policy_kwargs']['net_arch'] == [64, 64]
    assert SacConfig().sb3_kwargs('shaped')['policy_kwargs']['net_arch'] == [150, 150]


def test_settings_reject_unknown_keys_and_bad_values(tmp_path):
    with pytest.raises(ValueError, match="unknown key.*epsiodes"):
        from_mapping(TrainConfig, {'epsiodes': 10})
    with pytest.raises(ValueError, match="key 'episodes' expects int, got 'many'"):
        merged(TrainConfig(), {'episodes': 'many'}, 'cli')
    with pytest.raises(ValueError, match="condition 'sct' is not one of"):
        TrainConfig(condition='sct').validate()
    bad = tmp_path / 'bad.yaml'
    bad.write_text('train:\n  episodes: 5\nsacc:\n  gamma: 0.9\n')
    with pytest.raises(ValueError, match='bad.yaml: expected a mapping with sections'):
        load_yaml(bad)
    good = tmp_path / 'good.yaml'
    good.write_text('train:\n  episodes: 5\n  condition: sparse\nsac:\n  gamma: 0.9\n')
    train, sac = load_yaml(good)
    assert (train.episodes, train.condition, sac.gamma) == (5, 'sparse', 0.9)


def _rec(ep, outcome='success'):
    return EpisodeRecord(episode=ep, outcome=outcome, ret=1.5 * ep, length=10 + ep,
                         spill=outcome == 'spill', collision=outcome == 'collision',
                         wall_time=2.0 * ep, steps_total=11 * ep, judge='sim')


def test_one_episode_record_for_the_log_and_the_bag_table():
    from sct_learner.bags.episodes import EpisodeRecord as BagRecord
    assert BagRecord is EpisodeRecord
    bag_row = EpisodeRecord(3, 'spill', -1.25, 40, True, False, 12.5, judge='status',
                            steps_in_state={'pour': 9}, constraint_counts={'tilt_bound': 2},
                            template='pouring', robot_spill=True, missing_actions=1,
                            extra={'detail': 'ball1 bounced out'})
    line = bag_row.to_json()
    # The log's keys first; a field at its default is not written, extras are.
    keys = list(json.loads(line))
    assert keys[:9] == ['episode', 'outcome', 'return', 'length', 'spill', 'collision',
                        'wall_time', 'steps_total', 'intervention_steps']
    assert 'final_state' not in keys and 'robot_collision' not in keys
    assert EpisodeRecord.from_json(line) == bag_row
    full = bag_row.to_dict(every_field=True)
    assert full['final_state'] == '' and full['robot_collision'] is False
    with pytest.raises(ValueError, match="'spilt'"):
        EpisodeRecord.from_json(line.replace('"spill"', '"spilt"', 1))


def test_episode_log_resume_keeps_every_complete_episode(tmp_path):
    path = tmp_path / 'run' / 'episodes.jsonl'
    log = EpisodeLog(path)
    for ep in (1, 2, 3):
        log.append(_rec(ep, 'spill' if ep == 2 else 'success'))
    log.close()
    # A crash in the middle of writing episode 4:
    with open(path, 'a') as f:
        f.write('{"episode": 4, "outcome": "succ')
    again = EpisodeLog(path)
    assert [r.episode for r in again.records] == [1, 2, 3]
    assert again.dropped_partial_line.startswith('{"episode": 4')
    assert again.next_episode == 4 and again.wall_time == 6.0 and again.steps_total == 33
    again.append(_rec(4))
    again.close()
    lines = path.read_text().splitlines()
    assert [json.loads(line)['episode'] for line in lines] == [1, 2, 3, 4]
    assert json.loads(lines[1])['spill'] is True and json.loads(lines[0])['judge'] == 'sim'
    assert [r.outcome for r in read_log(path)] == ['success', 'spill', 'success', 'success']


def test_episode_log_refuses_going_back_and_corrupt_lines(tmp_path):
    log = EpisodeLog(tmp_path / 'e.jsonl')
    log.append(_rec(5))
    with pytest.raises(ValueError, match='episode 5 is not after the last logged episode 5'):
        log.append(_rec(5))
    log.close()
    (tmp_path / 'bad.jsonl').write_text('{"episode": 1}\n')
    with pytest.raises(ValueError, match='bad.jsonl:1: not an episode record'):
        EpisodeLog(tmp_path / 'bad.jsonl')


def test_rolling_rate_and_episodes_to_threshold(tmp_path):
    flags = [0, 1, 1, 0, 1, 1]
    assert np.allclose(rolling_rate(flags, 3), [0, 0.5, 2 / 3, 2 / 3, 2 / 3, 2 / 3])
    outcomes = ['spill'] * 5 + ['success'] * 10
    assert episodes_to_rate(outcomes, 0.9, 10) == 14   # 9 of the last 10 at episode 14
    assert episodes_to_rate(outcomes[:12], 0.9, 10) is None
    png = plot_learning_curves({'a': [outcomes, outcomes[:12]], 'b': [['collision'] * 8]},
                               tmp_path / 'curves.png', window=5)
    assert png.stat().st_size > 10_000


def test_mean_std_over_common_episodes_or_holding_stopped_runs():
    long, short = np.array([0.0, 0.5, 1.0, 1.0]), np.array([0.0, 1.0])
    mean, _ = mean_std([long, short])
    np.testing.assert_allclose(mean, [0.0, 0.75])
    mean, std = mean_std([long, short], hold_last=True)   # the stopped run holds 1.0
    np.testing.assert_allclose(mean, [0.0, 0.75, 1.0, 1.0])
    np.testing.assert_allclose(std, [0.0, 0.25, 0.0, 0.0])


def test_experiment_seeds_per_condition():
    from sct_learner.experiment import parse_args
    args = parse_args(['--conditions', 'sct-shaped,shaped', '--seeds', '0,1,2,3,4',
                       '--seeds-for', 'shaped=0,1,2'])
    assert args.seeds_by == {'sct-shaped': [0, 1, 2, 3, 4], 'shaped': [0, 1, 2]}
    for bad in ('sparse=0,1', 'shaped', 'shaped=0,x'):
        with pytest.raises(SystemExit):
            parse_args(['--conditions', 'sct-shaped,shaped', '--seeds-for', bad])


def test_experiment_sac_settings_are_part_of_the_variant(capsys, tmp_path):
    from sct_learner.experiment import parse_args, planned_runs
    args = parse_args(['--conditions', 'sct-shaped', '--seeds', '0,1', '--sac-param',
                       'bc_weight=0', '--sac-param', 'ent_coef=0.05'])
    assert args.variant == {'sac_parameters': {'bc_weight': 0, 'ent_coef': 0.05}}
    runs = planned_runs(args, tmp_path)
    assert [(c, s) for c, s, _, _ in runs] == [('sct-shaped', 0), ('sct-shaped', 1)]
    assert all(sac.bc_weight == 0.0 and sac.ent_coef == '0.05' for *_, sac in runs)
    for bad, named in (('bc_wieght=0', "unknown key(s) bc_wieght"),
                       ('bc_weight=abc', "'bc_weight' expects float, got 'abc'"),
                       ('bc_weight', 'KEY=VALUE')):
        with pytest.raises(SystemExit):
            parse_args(['--sac-param', bad])
        assert named in capsys.readouterr().err


def test_experiment_demonstrations_record_the_stand_ins_unsteadiness(capsys):
    from sct_learner.demos import DEMO_UNSTEADINESS
    from sct_learner.experiment import parse_args
    sct = ['--conditions', 'sct-shaped,sct-sparse', '--demos', '5']
    assert parse_args(sct).variant == {'demos': 5, 'demo_unsteadiness': DEMO_UNSTEADINESS}
    assert parse_args(sct + ['--demo-unsteadiness', '0']).variant == {
        'demos': 5, 'demo_unsteadiness': 0.0}
    for argv, named in ((['--demo-unsteadiness', '0.1'], '--demo-unsteadiness needs --demos'),
                        (sct + ['--demo-unsteadiness', 'nan'],
                         '--demo-unsteadiness must be 0 or more, got nan'),
                        (sct + ['--overlap', '--sac-param', 'learner=process'],
                         '--demos needs the learner thread with --overlap')):
        with pytest.raises(SystemExit):
            parse_args(argv)
        assert named in capsys.readouterr().err


def test_ctrl_c_stops_an_experiment_with_how_to_continue(capsys, tmp_path):
    """Ctrl-C (a KeyboardInterrupt in the main thread) during a single-job run: exit code 130,
    a line saying how to continue instead of a traceback, the finished episodes logged."""
    # A suite started in the background inherits SIGINT ignored, and interrupt_main() then
    # does nothing: give the test the handler an interactive shell gives the command.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    import _thread
    import threading
    from sct_learner.experiment import main
    log = tmp_path / 'exp' / 'sct-shaped-s0' / 'episodes.jsonl'

    def interrupt():
        wait_for(lambda: log.exists() and log.stat().st_size, 120, interval=0.1,
                 what='the first episode')
        _thread.interrupt_main()
    threading.Thread(target=interrupt, daemon=True).start()
    try:
        code = main(['experiment', '--conditions', 'sct-shaped', '--seeds', '0',
                     '--episodes', '50', '--jobs', '1', '--out', str(tmp_path / 'exp')])
    finally:
        signal.signal(signal.SIGINT, previous)
    assert code == 130
    err = capsys.readouterr().err
    assert 'experiment: interrupted; the runs keep their checkpoints' in err
    assert 'Traceback' not in err
    assert 1 <= len(read_log(log)) < 50


def test_experiment_workers_die_with_a_killed_experiment(tmp_path):
    """Two runs side by side; the experiment is killed outright (no cleanup of its own): its
    workers must not go on training on their own into the run folders."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(120 + os.getpid() % 60),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'sct_learner.experiment', '--conditions', 'sct-shaped',
         '--seeds', '0,1', '--episodes', '200', '--jobs', '2', '--out', str(tmp_path / 'exp')],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        logs = [tmp_path / 'exp' / f'sct-shaped-s{s}' / 'episodes.jsonl' for s in (0, 1)]
        wait_for(lambda: all(p.exists() and p.stat().st_size for p in logs)
                 or proc.poll() is not None, 240, interval=0.5, what='an episode in both runs')
        assert proc.poll() is None, f'experiment exited early ({proc.returncode})'
        workers = [c for c, cmd in child_processes(proc.pid)
                   if any('spawn_main' in part for part in cmd)]
        assert len(workers) == 2, workers
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        wait_for(lambda: not any(process_alive(w) for w in workers), 30, interval=0.2,
                 what='the workers to end with the killed experiment (they outlived it)')
        sizes = [p.stat().st_size for p in logs]
        time.sleep(2.0)
        assert [p.stat().st_size for p in logs] == sizes, 'the run logs still grow'
    finally:
        if proc.poll() is None:
            proc.kill()
        try:
            os.killpg(proc.pid, signal.SIGKILL)   # whatever is left of its group
        except ProcessLookupError:
            pass
