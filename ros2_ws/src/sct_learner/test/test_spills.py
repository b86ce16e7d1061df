"""`analyze --spills`: ball exits and fates of real in-process episodes, read from a run's log."""
import json

import pytest

from sct_learner.bags import analyze
from sct_sim.env import InProcessBackend
from sct_learner.episode_log import EpisodeLog, EpisodeRecord, read_log
from sct_learner.spills import ball_rows, report_lines
from sct_sim.scripted import SctPourScript


def scripted_episode(backend, seed, script):
    t = backend.reset(seed, seed)
    steps = 0
    while not (t.terminated or t.truncated):
        t = backend.step(seed, steps, script(t.observation, t.state))
        steps += 1
    return t, steps


@pytest.fixture(scope='module')
def run_dir(tmp_path_factory):
    """A run folder whose log holds scripted pours through the SCT, as a training run writes."""
    folder = tmp_path_factory.mktemp('runs') / 'scripted'
    backend = InProcessBackend('sct-shaped')
    log = EpisodeLog(folder / 'episodes.jsonl')
    poured = SctPourScript()
    # Over the ring, then tilted; and one that pours from far too high above the mug.
    high = SctPourScript(goal=(0.0, 0.1, 0.3))
    for episode, script in enumerate([poured, poured, high], start=1):
        t, steps = scripted_episode(backend, 40 + episode, script)
        log.append(EpisodeRecord(episode, t.outcome, 0.0, steps, t.outcome == 'spill',
                                 t.outcome == 'collision', 0.0,
                                 extra={'balls': list(t.balls), 'detail': t.detail}))
    log.close()
    return folder


def test_the_log_holds_ball_records_of_every_ended_episode(run_dir):
    records = read_log(run_dir / 'episodes.jsonl')
    assert len(records) == 3
    for r in records:
        balls = r.extra['balls']
        assert [b['ball'] for b in balls] == ['ball1', 'ball2']
        for b in balls:
            assert b['fate'] in ('in the mug', 'still in the thermos', 'bounced out of the mug',
                                 'knocked out by the other ball', 'hit the rim',
                                 'fell past the mug', 'in the air')
    rows = ball_rows(records)
    assert rows, 'some balls left the thermos'
    for row in rows:
        assert 60.0 < row['tilt_deg'] < 140.0 and row['ball_speed'] >= 0.0


def test_report_lists_each_spilled_episode_and_the_fates(run_dir):
    records = read_log(run_dir / 'episodes.jsonl')
    lines = report_lines('scripted', records)
    text = '\n'.join(lines)
    assert lines[0].startswith('scripted: 3 episodes')
    assert 'fates: ' in text
    for r in records:
        if r.outcome == 'spill':
            assert f'  episode {r.episode}:' in text
    assert 'tip over rim (mm)' in text


def test_analyze_spills_command(run_dir, tmp_path, capsys):
    status = analyze.main(['analyze', '--spills', str(run_dir), '-o', str(tmp_path)])
    out = capsys.readouterr().out
    assert status == 0
    assert 'scripted: 3 episodes' in out
    assert (tmp_path / 'spills.png').stat().st_size > 10_000


def test_analyze_spills_names_a_folder_without_a_log(tmp_path, capsys):
    assert analyze.main(['analyze', '--spills', str(tmp_path / 'nothing')]) == 1
    assert 'no episode log' in capsys.readouterr().err


def test_a_log_without_ball_records_says_so(tmp_path):
    log = EpisodeLog(tmp_path / 'episodes.jsonl')
    log.append(EpisodeRecord(1, 'spill', 0.0, 10, True, False, 0.0))
    log.close()
    lines = report_lines('old', read_log(tmp_path / 'episodes.jsonl'))
    assert 'no ball records' in lines[1]
    json.loads((tmp_path / 'episodes.jsonl').read_text())
