"""Per-episode log of a training run: one JSON object per line, flushed and synced per episode.

Keys of every record: episode, outcome, return, length, spill, collision, wall_time (seconds
since the run started, summed over resumed sessions), steps_total, intervention_steps (steps a
person drove), and optional extras.  The log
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
    """One finished episode."""

    episode: int
    """Episode id (1-based, continuous across resumed sessions)."""
    outcome: str
    """One of OUTCOMES."""
    ret: float
    """Undiscounted return (written as key 'return')."""
    length: int
    """Steps in the episode."""
    spill: bool
    collision: bool
    wall_time: float
    """Seconds since the run started when the episode ended."""
    steps_total: int = 0
    """Environment steps of the run up to and including this episode."""
    intervention_steps: int = 0
    """Steps of this episode a person drove instead of the policy (teleop interventions; all
    of them for an episode recorded as a demonstration)."""
    extra: dict = dataclasses.field(default_factory=dict)
    """Further per-episode figures (SCT states visited, constraint counts, judge source...)."""

    def to_json(self) -> str:
        data = {'episode': self.episode, 'outcome': self.outcome, 'return': self.ret,
                'length': self.length, 'spill': self.spill, 'collision': self.collision,
                'wall_time': round(self.wall_time, 3), 'steps_total': self.steps_total,
                'intervention_steps': self.intervention_steps}
        data.update(self.extra)
        return json.dumps(data, sort_keys=False)

    @classmethod
    def from_json(cls, line: str) -> 'EpisodeRecord':
        data = json.loads(line)
        base = {k: data.pop(k) for k in ('episode', 'outcome', 'length', 'spill', 'collision',
                                         'wall_time')}
        ret = data.pop('return')
        steps_total = data.pop('steps_total', 0)
        intervention_steps = data.pop('intervention_steps', 0)
        if base['outcome'] not in OUTCOMES:
            raise ValueError(f'outcome {base["outcome"]!r} is not one of {OUTCOMES}')
        return cls(ret=ret, steps_total=steps_total, intervention_steps=intervention_steps,
                   extra=data, **base)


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
