"""The console of a training run: one progress bar, warnings and errors above it, full logs in
files.  ROS-free; the learner in process, `bringup` and `experiment` all use it.

``EpisodeProgress`` is the bar: episodes done of the budget, success, spill and collision rate
over the stop-rule window, environment steps per second of this session and tqdm's ETA.
``LogFollower`` reads the episode records a learner in another process appends to its
``episodes.jsonl``.  ``shown_on_console`` decides which lines of a node's output reach the
terminal (everything goes to the node's log file).
"""
from __future__ import annotations

import pathlib
import re
import time
from typing import Iterable, Optional

from sct_learner.episode_log import EpisodeRecord

# A line of the ROS 2 console format: [LEVEL] [stamp] [logger]: message.
_ROS_LINE = re.compile(r'^\[(DEBUG|INFO|WARN|ERROR|FATAL)\] \[')


def shown_on_console(line: str) -> bool:
    """True for the lines a person must see: ROS warnings, errors and fatal messages, and
    anything that is not a ROS log line (a Python traceback, a crash message).  INFO and
    DEBUG lines stay in the log file, as do the learner's RUN_DIR marker and blank lines."""
    match = _ROS_LINE.match(line)
    if match:
        return match.group(1) not in ('DEBUG', 'INFO')
    return bool(line.strip()) and not line.startswith('RUN_DIR ')


class EpisodeProgress:
    """A tqdm bar over episodes with the run's running rates."""

    def __init__(self, total: int, done: Iterable[EpisodeRecord] = (), window: int = 20,
                 desc: str = '', enabled: bool = True, position: Optional[int] = None,
                 file=None):
        from tqdm import tqdm
        self.records = list(done)
        self.window = window
        self.steps = 0      # steps of the episodes finished in this session, all runs
        self.t0 = time.monotonic()
        self.bar = tqdm(total=total, initial=len(self.records), unit='ep', desc=desc,
                        dynamic_ncols=True, disable=not enabled, position=position, file=file,
                        leave=True, bar_format='{desc} {n_fmt}/{total_fmt} episodes |{bar}| '
                                               '[{elapsed}<{remaining}]{postfix}')
        self._postfix()

    def rates(self) -> dict:
        last = self.records[-self.window:]
        n = max(1, len(last))
        return {'success': sum(r.outcome == 'success' for r in last) / n,
                'spill': sum(bool(r.spill) for r in last) / n,
                'collision': sum(bool(r.collision) for r in last) / n}

    def steps_per_second(self) -> float:
        # Summed over the episodes, not read from steps_total: that counts per run, and the
        # records of several runs interleave here (it went negative).
        return self.steps / max(1e-9, time.monotonic() - self.t0)

    def _postfix(self):
        r = self.rates()
        self.bar.set_postfix_str(
            f'success {r["success"]:.2f} spill {r["spill"]:.2f} collision {r["collision"]:.2f} '
            f'(last {self.window}), {self.steps_per_second():.0f} steps/s', refresh=False)

    def update(self, record: EpisodeRecord):
        self.records.append(record)
        self.steps += int(record.length)
        self._postfix()
        self.bar.update(1)

    def write(self, line: str):
        """Print a line above the bar."""
        self.bar.write(line, file=self.bar.fp)

    def close(self):
        self.bar.close()


class LogFollower:
    """New complete records of an episodes.jsonl that another process appends to."""

    def __init__(self, path):
        self.path = pathlib.Path(path)
        self.offset = 0
        self.pending = b''

    def skip_existing(self) -> list[EpisodeRecord]:
        """The records already in the file; later ``poll`` calls return only newer ones."""
        return self.poll()

    def poll(self) -> list[EpisodeRecord]:
        if not self.path.exists():
            return []
        with open(self.path, 'rb') as f:
            f.seek(self.offset)
            data = f.read()
        self.offset += len(data)
        *complete, self.pending = (self.pending + data).split(b'\n')
        return [EpisodeRecord.from_json(line.decode('utf-8', errors='replace'))
                for line in complete if line.strip()]


class RunsProgress:
    """One bar over the episodes of several runs, each a learner (a process or a thread)
    appending to <runs_dir>/<run>/episodes.jsonl; a thread polls the logs.  Use as a context
    manager; ``write`` prints a line above the bar."""

    def __init__(self, run_dirs, episodes_per_run: int, window: int = 20, desc: str = '',
                 period: float = 0.5, enabled: bool = True, file=None):
        import threading
        self.followers = [LogFollower(pathlib.Path(d) / 'episodes.jsonl') for d in run_dirs]
        done = [r for f in self.followers for r in f.skip_existing()]
        self.progress = EpisodeProgress(episodes_per_run * len(self.followers), done,
                                        window=window, desc=desc, enabled=enabled, file=file)
        self.period = period
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._poll_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()
        self.poll()
        self.progress.close()

    def _poll_forever(self):
        while not self.stop.wait(self.period):
            self.poll()

    def poll(self):
        for follower in self.followers:
            try:
                records = follower.poll()
            except ValueError:
                continue    # a run folder of an earlier variant; the learner reports it
            with self.lock:
                for record in records:
                    self.progress.update(record)

    def write(self, line: str):
        with self.lock:
            self.progress.write(line)
