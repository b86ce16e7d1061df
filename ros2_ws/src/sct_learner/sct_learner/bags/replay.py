"""When to republish each message of a bag: the timing part of replay, without ROS.

A message recorded at time t is due at (t - t_start - start_offset) / rate seconds after the
replay starts, where t_start is the bag's first message.  Messages before the start offset
and topics outside the filter are skipped.  This module never imports rclpy.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Iterator

from .reader import BagMessage


@dataclasses.dataclass
class ReplayParams:
    """What to replay and how fast."""

    rate: float = 1.0
    """Playback speed factor: 2.0 replays twice as fast as recorded."""
    topics: tuple[str, ...] | None = None
    """Only these topics (None: every topic of the bag)."""
    start_offset: float = 0.0
    """Seconds into the bag (from its first message) at which the replay starts."""

    def __post_init__(self):
        if not (isinstance(self.rate, (int, float)) and math.isfinite(self.rate)
                and self.rate > 0):
            raise ValueError(f'rate must be a finite number > 0, got {self.rate!r}')
        if not (math.isfinite(self.start_offset) and self.start_offset >= 0):
            raise ValueError(f'start_offset must be >= 0 s, got {self.start_offset!r}')
        if self.topics is not None:
            self.topics = tuple(self.topics)


def replay_schedule(messages: Iterable[BagMessage], bag_start_ns: int,
                    params: ReplayParams) -> Iterator[tuple[float, BagMessage]]:
    """(seconds after the replay start, message) for every message to publish, in order."""
    first_ns = bag_start_ns + round(params.start_offset * 1e9)
    wanted = set(params.topics) if params.topics is not None else None
    for msg in messages:
        if msg.stamp_ns < first_ns or (wanted is not None and msg.topic not in wanted):
            continue
        yield (msg.stamp_ns - first_ns) * 1e-9 / params.rate, msg
