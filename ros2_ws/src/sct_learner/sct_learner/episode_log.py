"""Per-episode log of a training run: one JSON object per line, flushed and synced per episode.

Keys of every record: episode, outcome, return, length, spill, collision, wall_time (seconds
since the run started, summed over resumed sessions), steps_total, intervention_steps (steps a
person drove), then judge, steps_in_state, constraint_counts and further figures.  The log
is the run's record of truth: a resumed run continues its episode numbering from it and never
rewrites a complete line.  A line cut short by a crash is the only thing dropped on resume, and
it is reported.
"""
from __future__ import annotations

import dataclasses
import json
import os
import pathlib

OUTCOMES = ('success', 'spill', 'collision', 'timeout', 'failure', 'aborted')


@dataclasses.dataclass
class EpisodeRecord:
    """One episode: a line of a training run's episode log, and a row of the episode table that
    sct_learner.bags.episodes rebuilds from a bag's messages (the same record, so the two can
    be compared and plotted alike).  The fields after ``constraint_counts`` are the bag's: a
    learner's log leaves them at their defaults and does not write them."""

    episode: int
    """Episode id (1-based, continuous across resumed sessions; SctStatus.episode)."""
    outcome: str
    """One of OUTCOMES."""
    ret: float
    """Undiscounted return, the sum of the step rewards (written as key 'return')."""
    length: int
    """Steps in the episode."""
    spill: bool
    collision: bool
    wall_time: float
    """Log: seconds since the run started when the episode ended.  Bag: seconds from the
    bag's first message to the episode's last message."""
    steps_total: int = 0
    """Environment steps of the run up to and including this episode (log only)."""
    intervention_steps: int = 0
    """Steps of this episode a person drove instead of the policy (teleop interventions; all
    of them for an episode recorded as a demonstration; SctAction.source in a bag)."""
    judge: str = ''
    """Who decided the outcome: 'sim', 'operator', 'status' (the engine's final status in a
    bag), the source of an EpisodeOutcome, or 'none'."""
    steps_in_state: dict = dataclasses.field(default_factory=dict)
    """Steps after which the FSM was in each state (the start state counted from 0)."""
    constraint_counts: dict = dataclasses.field(default_factory=dict)
    """Steps in which each named constraint acted."""
    template: str = ''
    """SctStatus.template_name of the episode."""
    constraint_steps: int = 0
    """Steps in which any active constraint changed the target."""
    seconds_in_state: dict = dataclasses.field(default_factory=dict)
    """Seconds spent in each SCT state (bag receive time)."""
    final_state: str = ''
    """SCT state after the last step."""
    robot_spill: bool = False
    """A RobotState of the episode had its spill flag set."""
    robot_collision: bool = False
    """A RobotState of the episode had its collision flag set."""
    start_time: float = 0.0
    """Receive time of the episode's first message, s since the epoch."""
    missing_actions: int = 0
    """Steps answered by a status whose /sct/action is not in the bag (a recorder that matched
    the learner late, or lost messages): the bag is then not the whole episode."""
    extra: dict = dataclasses.field(default_factory=dict)
    """Further per-episode figures (the sim's detail, the balls' fates...)."""

    def to_dict(self, every_field: bool = False) -> dict:
        """The log's keys (episode ... intervention_steps) first, then the other fields (all
        of them with `every_field`, else those not at their defaults), then `extra`."""
        data = {'episode': self.episode, 'outcome': self.outcome, 'return': self.ret,
                'length': self.length, 'spill': self.spill, 'collision': self.collision,
                'wall_time': round(self.wall_time, 3), 'steps_total': self.steps_total,
                'intervention_steps': self.intervention_steps}
        for f in dataclasses.fields(self):
            if f.name in _LOGGED:
                continue
            value = getattr(self, f.name)
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            if every_field or value != default:
                data[f.name] = dict(value) if isinstance(value, dict) else value
        data.update(self.extra)
        return data

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=False)

    @classmethod
    def from_json(cls, line: str) -> 'EpisodeRecord':
        data = json.loads(line)
        base = {k: data.pop(k) for k in _REQUIRED}
        base['ret'] = data.pop('return')
        if base['outcome'] not in OUTCOMES:
            raise ValueError(f'outcome {base["outcome"]!r} is not one of {OUTCOMES}')
        names = {f.name for f in dataclasses.fields(cls)} - _LOGGED | {'steps_total',
                                                                       'intervention_steps'}
        fields = {k: data.pop(k) for k in list(data) if k in names}
        return cls(**base, **fields, extra=data)


_REQUIRED = ('episode', 'outcome', 'length', 'spill', 'collision', 'wall_time')
_LOGGED = {*_REQUIRED, 'ret', 'steps_total', 'intervention_steps', 'extra'}


class EpisodeLog:
    """Append-only JSONL episode log at ``path`` (created with its folder if missing)."""

    def __init__(self, path):
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.records: list[EpisodeRecord] = []
        self.dropped_partial_line = ''
        if self.path.exists():
            self._load()
        self._file = open(self.path, 'a', encoding='utf-8')

    def _load(self):
        raw = self.path.read_bytes()
        text = raw.decode('utf-8', errors='replace')
        lines = text.split('\n')
        complete, tail = lines[:-1], lines[-1]
        for number, line in enumerate(complete, 1):
            if not line.strip():
                continue
            try:
                self.records.append(EpisodeRecord.from_json(line))
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f'{self.path}:{number}: not an episode record ({exc}): '
                                 f'{line[:80]!r}') from exc
        if tail.strip():
            # The process died while writing this line: keep the file consistent by cutting it.
            self.dropped_partial_line = tail
            with open(self.path, 'r+b') as f:
                f.truncate(len(raw) - len(tail.encode('utf-8', errors='replace')))

    @property
    def next_episode(self) -> int:
        return self.records[-1].episode + 1 if self.records else 1

    @property
    def wall_time(self) -> float:
        return self.records[-1].wall_time if self.records else 0.0

    @property
    def steps_total(self) -> int:
        return self.records[-1].steps_total if self.records else 0

    def append(self, record: EpisodeRecord):
        if self.records and record.episode <= self.records[-1].episode:
            raise ValueError(f'episode {record.episode} is not after the last logged episode '
                             f'{self.records[-1].episode}')
        self._file.write(record.to_json() + '\n')
        self._file.flush()
        os.fsync(self._file.fileno())
        self.records.append(record)

    def success_rate(self, window: int) -> float:
        """Fraction of successes over the last ``window`` episodes (0 with no episode)."""
        last = self.records[-window:]
        return sum(r.outcome == 'success' for r in last) / len(last) if last else 0.0

    def close(self):
        self._file.close()


def read_log(path) -> list[EpisodeRecord]:
    """All complete records of a log file, without modifying it."""
    records = []
    text = pathlib.Path(path).read_text(encoding='utf-8', errors='replace')
    for line in text.split('\n')[:-1]:
        if line.strip():
            records.append(EpisodeRecord.from_json(line))
    return records
