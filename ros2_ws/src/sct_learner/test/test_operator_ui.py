"""The operator's judgment desk: judging, grace-period undo, refusals, reminders, screen."""
import pytest

from sct_learner.operator_ui import CLEAR, OperatorDesk, OperatorParams


def ended_episode(desk, episode=4, steps=6, now=0.0):
    for step in range(steps):
        desk.on_status(episode, step, 'Tilt', 0.1, step == steps - 1, now)


def test_judgment_is_published_after_the_grace_period():
    desk = OperatorDesk(OperatorParams(grace_period=2.0))
    ended_episode(desk)
    assert desk.waiting == 4
    assert 'EPISODE 4 ENDED after 6 steps' in '\n'.join(desk.lines(0.0))
    desk.on_key('s', 10.0)
    assert desk.poll(11.9).publish is None
    judged = desk.poll(12.0).publish
    assert (judged.episode, judged.outcome, judged.steps) == (4, 'success', 6)
    assert desk.poll(13.0).publish is None  # once only
    assert desk.published == {4: 'success'}


def test_undo_within_the_grace_period_takes_the_judgment_back():
    desk = OperatorDesk(OperatorParams(grace_period=3.0))
    ended_episode(desk)
    desk.on_key('p', 0.0)
    desk.on_key('u', 1.0)
    assert desk.pending is None and desk.waiting == 4
    assert 'undone' in desk.message
    assert desk.poll(10.0).publish is None
    desk.on_key('F', 10.0)  # upper case works too
    assert desk.poll(13.0).publish.outcome == 'failure'


def test_undo_after_publication_is_refused():
    desk = OperatorDesk(OperatorParams(grace_period=0.5))
    ended_episode(desk)
    desk.on_key('s', 0.0)
    desk.poll(1.0)
    desk.on_key('u', 1.1)
    assert 'too late' in desk.message
    assert desk.published == {4: 'success'}


def test_another_key_during_the_grace_period_replaces_the_judgment():
    desk = OperatorDesk(OperatorParams(grace_period=1.0))
    ended_episode(desk)
    desk.on_key('s', 0.0)
    desk.on_key('p', 0.8)
    assert desk.poll(1.5).publish is None  # the grace period restarted with the change
    assert desk.poll(1.8).publish.outcome == 'spill'


@pytest.mark.parametrize('setup, expected', [
    (lambda d: None, 'no episode is waiting'),
    (lambda d: d.on_status(2, 3, 'Translational', 0.3, False, 0.0), 'still running'),
])
def test_judgments_without_an_ended_episode_are_refused(setup, expected):
    desk = OperatorDesk()
    setup(desk)
    desk.on_key('s', 0.0)
    assert desk.pending is None
    assert 'refused' in desk.message and expected in desk.message
    assert expected in '\n'.join(desk.lines(0.0))


def test_a_second_judgment_of_a_published_episode_is_refused():
    desk = OperatorDesk(OperatorParams(grace_period=0.0))
    ended_episode(desk)
    desk.on_key('s', 0.0)
    assert desk.poll(0.0).publish.episode == 4
    desk.on_status(4, 5, 'Tilt', 0.1, True, 0.1)  # a repeated terminal status
    desk.on_key('f', 0.2)
    assert 'already judged' in desk.message
    assert desk.poll(5.0).publish is None


def test_the_next_episode_clears_the_old_wait():
    desk = OperatorDesk()
    ended_episode(desk, episode=4)
    desk.on_status(5, 0, 'Translational', 0.4, False, 1.0)
    assert desk.waiting is None
    assert 'episode 4 was not judged here' in desk.message
    desk.on_status(4, 5, 'Tilt', 0.1, True, 1.1)  # late message: ignored
    assert desk.waiting is None and desk.episode == 5


def test_reminder_bell_while_an_episode_waits():
    desk = OperatorDesk(OperatorParams(remind_every=5.0))
    ended_episode(desk, now=0.0)
    assert not desk.poll(4.0).bell
    assert desk.poll(5.0).bell
    assert not desk.poll(6.0).bell
    assert desk.poll(10.0).bell
    assert desk.render(10.0, bell=True).endswith('\a')


def test_keys_for_reset_and_quit():
    desk = OperatorDesk()
    assert desk.on_key('r', 0.0) == 'confirm_reset'
    desk.on_confirm_result(False, 'no reset is waiting for confirmation')
    assert 'not confirmed' in desk.message
    desk.on_robot('robot at home: reset the scene, then confirm', confirming=True)
    assert 'press r' in '\n'.join(desk.lines(0.0))
    ended_episode(desk)
    desk.on_key('s', 0.0)
    desk.on_key('q', 0.1)
    assert not desk.quit and 'not published yet' in desk.message
    desk.on_key('u', 0.2)
    desk.on_key('q', 0.3)
    assert desk.quit


def test_screen_is_a_full_redraw_with_crlf_lines():
    desk = OperatorDesk()
    desk.on_status(1, 2, 'Pour', 0.5, False, 0.0)
    screen = desk.render(0.0)
    assert screen.startswith(CLEAR)
    assert 'episode 1   step 2   state Pour' in screen
    assert '\r\n' in screen and '\n' not in screen.replace('\r\n', '')


def test_bad_parameters():
    with pytest.raises(ValueError, match='grace_period'):
        OperatorParams(grace_period=-1.0)
    with pytest.raises(ValueError, match='remind_every'):
        OperatorParams(remind_every=0.0)
