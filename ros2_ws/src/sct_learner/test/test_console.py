"""The console of a run: which node lines reach the terminal, the progress bar's figures, and
following an episode log that another process is still writing."""
import io

from sct_learner.console import EpisodeProgress, LogFollower, RunsProgress, shown_on_console
from sct_learner.episode_log import EpisodeLog, EpisodeRecord


def record(episode, outcome, steps_total):
    return EpisodeRecord(episode=episode, outcome=outcome, ret=0.0, length=10,
                         spill=outcome == 'spill', collision=outcome == 'collision',
                         wall_time=float(episode), steps_total=steps_total)


def test_only_warnings_errors_and_non_ros_lines_reach_the_terminal():
    assert not shown_on_console('[INFO] [1797356725.8] [sim]: episode 3 ended: timeout')
    assert not shown_on_console('[DEBUG] [1797356725.8] [sct_engine]: step 4')
    assert shown_on_console('[WARN] [1797356725.8] [sim]: target rejected: nan')
    assert shown_on_console('[ERROR] [1797356725.8] [train]: the graph stopped answering')
    assert shown_on_console('[FATAL] [1797356725.8] [sct_recorder]: cannot write')
    assert shown_on_console('Traceback (most recent call last):')
    assert not shown_on_console('RUN_DIR runs/x')
    assert not shown_on_console('   ')


def test_progress_shows_the_windowed_rates_of_the_run():
    done = [record(1, 'spill', 10), record(2, 'collision', 20)]
    screen = io.StringIO()
    bar = EpisodeProgress(10, done, window=3, desc='sct-shaped', file=screen)
    bar.update(record(3, 'success', 30))
    bar.update(record(4, 'success', 40))
    assert bar.bar.n == 4
    rates = bar.rates()       # the last three: collision, success, success
    assert rates == {'success': 2 / 3, 'spill': 0.0, 'collision': 1 / 3}
    assert bar.steps_per_second() > 0          # 20 steps of this session
    bar.write('[sim] [WARN] a warning')
    bar.close()
    shown = screen.getvalue().replace('\r', '\n').splitlines()
    assert '[sim] [WARN] a warning' in shown
    assert 'sct-shaped 4/10 episodes' in shown[-1]
    assert 'success 0.67 spill 0.00 collision 0.33 (last 3)' in shown[-1]
    assert 'steps/s' in shown[-1]


def test_steps_per_second_counts_this_sessions_episodes_of_every_run():
    # Two resumed runs whose records interleave: run A at 1000 steps, run B at 100.
    bar = EpisodeProgress(10, [record(9, 'success', 1000)], file=io.StringIO())
    bar.update(record(3, 'timeout', 110))      # run B's next episode (10 steps)
    bar.update(record(10, 'timeout', 1010))    # run A's
    assert bar.steps == 20
    assert bar.steps_per_second() > 0
    bar.close()


def test_follower_returns_each_complete_record_once(tmp_path):
    path = tmp_path / 'episodes.jsonl'
    follower = LogFollower(path)
    assert follower.poll() == []               # not written yet
    log = EpisodeLog(path)
    log.append(record(1, 'timeout', 10))
    assert [r.episode for r in follower.skip_existing()] == [1]
    line = record(2, 'success', 20).to_json()
    with open(path, 'a') as f:                 # a learner in the middle of writing a line
        f.write(line[:15])
    assert follower.poll() == []
    with open(path, 'a') as f:
        f.write(line[15:] + '\n')
    assert [r.episode for r in follower.poll()] == [2]
    assert follower.poll() == []
    log.close()


def test_runs_progress_counts_the_episodes_of_every_run(tmp_path):
    logs = [EpisodeLog(tmp_path / name / 'episodes.jsonl') for name in ('a', 'b')]
    logs[0].append(record(1, 'success', 10))
    screen = io.StringIO()
    with RunsProgress([tmp_path / 'a', tmp_path / 'b'], 3, window=5, file=screen,
                      period=0.01) as progress:
        logs[1].append(record(1, 'spill', 10))
        logs[1].append(record(2, 'success', 20))
    assert ' 3/6 episodes' in screen.getvalue().replace('\r', '\n').splitlines()[-1]
    assert [r.outcome for r in progress.progress.records] == ['success', 'spill', 'success']
    for log in logs:
        log.close()
