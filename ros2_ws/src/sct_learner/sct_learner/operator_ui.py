"""The operator's judgment desk (ROS-free): state machine and terminal screen.

A person watching the real robot judges every episode.  The desk follows the SCT status stream
(episode, step, SCT state), notices when an episode ends (terminated or truncated), asks for the
judgment and hands it to the node for publishing.

Keys:

    s  success        p  spill        f  failure
    u  undo the judgment not yet published
    r  the scene is reset (the node confirms it to the bridge)
    q  quit

Undo works by holding: a judgment is published only ``grace_period`` seconds after its key was
pressed.  Until then ``u`` takes it back (and another outcome key replaces it); afterwards it
is on the topic and the learner uses the first judgment it receives, so it cannot be undone.
Keys that judge nothing are refused with a message: no episode waiting, episode already judged.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

#: Outcome keys and the outcome names they stand for.
OUTCOME_KEYS = {'s': 'success', 'p': 'spill', 'f': 'failure'}
KEYS_HELP = 's success  p spill  f failure  u undo  r scene reset done  q quit'
CLEAR = '\x1b[H\x1b[2J'
BELL = '\a'


@dataclasses.dataclass
class OperatorParams:
    """Behaviour of the judgment desk."""

    grace_period: float = 3.0
    """Seconds a judgment is held before it is published; `u` takes it back until then."""
    remind_every: float = 10.0
    """Seconds between reminders (terminal bell) while an ended episode waits for a judgment."""

    def __post_init__(self):
        if not self.grace_period >= 0:
            raise ValueError(f'grace_period must be >= 0, got {self.grace_period}')
        if not self.remind_every > 0:
            raise ValueError(f'remind_every must be > 0, got {self.remind_every}')


@dataclasses.dataclass
class Judgment:
    """A person's verdict on one episode."""

    episode: int
    outcome: str
    """'success', 'spill' or 'failure'."""
    steps: int
    """Steps the episode lasted."""
    pressed_at: float
    """Time the key was pressed (s, the caller's clock)."""


@dataclasses.dataclass
class Poll:
    """What the node must do after a poll."""

    publish: Optional[Judgment] = None
    """A judgment whose grace period is over: publish it now."""
    bell: bool = False
    """Ring the terminal bell (reminder)."""


class OperatorDesk:
    """State of the operator UI; every method takes the time explicitly (seconds)."""

    def __init__(self, params: Optional[OperatorParams] = None):
        self.params = params or OperatorParams()
        self.episode: Optional[int] = None
        self.step: Optional[int] = None
        self.state = ''
        self.distance: Optional[float] = None
        self.waiting: Optional[int] = None
        """Episode that ended and waits for a judgment."""
        self.waiting_steps = 0
        self.waiting_since = 0.0
        self._last_reminder = 0.0
        self.pending: Optional[Judgment] = None
        self.published: dict[int, str] = {}
        """Judgments this desk published, by episode."""
        self.history: list[tuple[int, str, str]] = []
        """(episode, outcome, source) of outcomes seen on the topic, newest last."""
        self.robot_line = ''
        self.robot_confirming = False
        self.message = ''
        self.quit = False

    # ---------------------------------------------------------------- inputs
    def on_status(self, episode: int, step: int, state: str, distance: float,
                  ended: bool, now: float) -> None:
        """One SctStatus: live display, and the episode's end when ``ended``."""
        if self.episode is not None and episode < self.episode:
            return  # late message of an older episode
        if self.waiting is not None and episode > self.waiting:
            if self.pending is None and self.waiting not in self.published:
                self.message = (f'episode {self.waiting} was not judged here; episode '
                                f'{episode} runs')
            self.waiting = None
        self.episode, self.step, self.state = episode, step, state
        self.distance = distance
        if ended and episode not in self.published and self.waiting != episode and (
                self.pending is None or self.pending.episode != episode):
            self.waiting = episode
            self.waiting_steps = step + 1
            self.waiting_since = now
            self._last_reminder = now
            self.message = ''

    def on_outcome(self, episode: int, outcome: str, source: str) -> None:
        """An EpisodeOutcome seen on the topic (ours or another judge's)."""
        self.history.append((episode, outcome, source))
        del self.history[:-5]

    def on_robot(self, message: str, confirming: bool) -> None:
        """The bridge's diagnostics: its state line, and whether it waits for key r."""
        self.robot_line = message
        self.robot_confirming = confirming

    def on_key(self, key: str, now: float) -> Optional[str]:
        """Handle one key; returns 'confirm_reset' when the node must call the bridge."""
        key = key.lower()
        if key in OUTCOME_KEYS:
            self._judge(OUTCOME_KEYS[key], now)
        elif key == 'u':
            self._undo()
        elif key == 'r':
            self.message = 'confirming the scene reset to the robot...'
            return 'confirm_reset'
        elif key == 'q':
            if self.pending is not None:
                self.message = (f'the judgment of episode {self.pending.episode} is not '
                                'published yet: wait for it or undo it (u) before quitting')
            else:
                self.quit = True
        elif key.strip():
            self.message = f'key {key!r} does nothing; keys: {KEYS_HELP}'
        return None

    def _judge(self, outcome: str, now: float) -> None:
        if self.pending is not None:
            previous = self.pending.outcome
            self.pending = dataclasses.replace(self.pending, outcome=outcome, pressed_at=now)
            self.message = (f'episode {self.pending.episode}: {previous} changed to {outcome}')
            return
        if self.waiting is None:
            if self.episode is not None and self.episode in self.published:
                self.message = (f'refused: episode {self.episode} is already judged '
                                f'({self.published[self.episode]}) and published')
            elif self.episode is not None:
                self.message = (f'refused: episode {self.episode} is still running; judge it '
                                'when it has ended')
            else:
                self.message = 'refused: no episode is waiting for a judgment'
            return
        self.pending = Judgment(self.waiting, outcome, self.waiting_steps, now)
        self.waiting = None
        self.message = (f'episode {self.pending.episode}: {outcome} (u undoes it within '
                        f'{self.params.grace_period:g} s)')

    def _undo(self) -> None:
        if self.pending is not None:
            j = self.pending
            self.pending = None
            self.waiting = j.episode
            self.waiting_steps = j.steps
            self.message = f'undone: episode {j.episode} waits for a judgment again'
        elif self.published:
            episode = max(self.published)
            self.message = (f'too late to undo: the judgment of episode {episode} '
                            f'({self.published[episode]}) is published')
        else:
            self.message = 'nothing to undo'

    def on_confirm_result(self, success: bool, message: str) -> None:
        self.message = ('scene reset confirmed: ' if success else 'scene reset not confirmed: ') \
            + message

    def poll(self, now: float) -> Poll:
        """Publish a judgment whose grace period ended; remind while an episode waits."""
        out = Poll()
        j = self.pending
        if j is not None and now - j.pressed_at >= self.params.grace_period:
            self.pending = None
            self.published[j.episode] = j.outcome
            self.message = f'published: episode {j.episode} = {j.outcome}'
            out.publish = j
        if self.waiting is not None and now - self._last_reminder >= self.params.remind_every:
            self._last_reminder = now
            out.bell = True
        return out

    # ---------------------------------------------------------------- screen
    def lines(self, now: float) -> list[str]:
        """The screen as text lines (no escape codes)."""
        rule = '-' * 72
        out = ['RL-SCT operator: judge every episode of the real robot', rule]
        if self.episode is None:
            out.append('no episode yet (waiting for /sct/status)')
        else:
            distance = '' if self.distance is None else f'   distance {self.distance:.3f}'
            out.append(f'episode {self.episode}   step {self.step}   state {self.state}'
                       f'{distance}')
        out.append(f'robot: {self.robot_line or "no diagnostics from the bridge"}')
        if self.robot_confirming:
            out.append('>>> ROBOT AT HOME: put the scene back, then press r <<<')
        out.append(rule)
        if self.waiting is not None:
            waited = now - self.waiting_since
            out.append(f'>>> EPISODE {self.waiting} ENDED after {self.waiting_steps} steps: '
                       f'judge it: s success, p spill, f failure <<<')
            out.append(f'    the learner waits for this judgment ({waited:.0f} s so far)')
        if self.pending is not None:
            left = max(0.0, self.params.grace_period - (now - self.pending.pressed_at))
            out.append(f'pending: episode {self.pending.episode} = {self.pending.outcome}, '
                       f'published in {left:.1f} s (u to undo)')
        if self.history:
            seen = ', '.join(f'{e}={o} ({s})' for e, o, s in self.history[-3:])
            out.append(f'outcomes on the topic: {seen}')
        out.append(rule)
        if self.message:
            out.append(f'> {self.message}')
        out.append(f'keys: {KEYS_HELP}')
        return out

    def render(self, now: float, bell: bool = False) -> str:
        """The full screen for a terminal in raw/cbreak mode (clear, then CR LF lines)."""
        return CLEAR + '\r\n'.join(self.lines(now)) + '\r\n' + (BELL if bell else '')
