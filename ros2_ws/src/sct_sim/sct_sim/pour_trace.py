"""Where each ball left the thermos and where it went: the facts behind a spill (ROS-free).

A :class:`PourTracer` is fed one sample at a time (the sim feeds it every control tick, the bag
analysis every recorded robot state): the time, the thermos-tip pose, the mug-tip position,
the ball centres and where each ball is ('thermos', 'mug' or 'outside', as
:mod:`sct_sim.events` decides it).  At the end of an episode :meth:`PourTracer.report` gives one
:class:`BallReport` per ball:

* **exit**: the moment the ball left the thermos: the thermos' tilt from vertical (deg) and its
  tilt rate (deg/s), the tip's height over the mug rim, the tip's horizontal offset from the
  mug axis (mug-frame x and y, m), and the ball's speed (m/s);
* **fate**: ``in the mug``, ``still in the thermos``, ``bounced out of the mug`` (it was in the
  bore and left it), ``knocked out by the other ball`` (it touched the other ball after
  leaving the thermos and never got into the bore), ``hit the rim`` (it came down on the rim
  or the wall's top), ``fell past the mug`` (it came down outside the mug) or ``in the air``
  (it had not come down yet when the episode ended);
* **crossing**: where the ball centre came down through the rim plane (+ one ball radius),
  as its horizontal distance from the mug axis (m).

Samples at a coarse rate (a bag's 10 Hz states) give the same fates, with exit figures from
the nearest sample.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

from sct_sim.scene import BALL_RADIUS, MUG_OUTER_RADIUS, MUG_SHAPE

#: Fates of a ball, in the order a report lists them.
IN_MUG = 'in the mug'
IN_THERMOS = 'still in the thermos'
BOUNCED_OUT = 'bounced out of the mug'
KNOCKED_OUT = 'knocked out by the other ball'
HIT_RIM = 'hit the rim'
PAST_MUG = 'fell past the mug'
IN_AIR = 'in the air'
FATES = (IN_MUG, IN_THERMOS, BOUNCED_OUT, KNOCKED_OUT, HIT_RIM, PAST_MUG, IN_AIR)

# MUG_OUTER_RADIUS (sct_sim.scene): a ball centre crossing the rim plane between the bore
# radius less a ball radius and the outer radius plus a ball radius lands on the rim.


@dataclasses.dataclass
class BallExit:
    """The moment a ball left the thermos."""

    time: float
    """Time since the episode started (s)."""
    tilt_deg: float
    """Tilt of the thermos axis from vertical (deg)."""
    tilt_rate_deg_s: float
    """Rate of that tilt at the moment (deg/s; from the previous sample)."""
    tip_height: float
    """Height of the thermos tip over the mug rim (m)."""
    tip_offset: tuple
    """Horizontal offset of the thermos tip from the mug axis, mug-frame (x, y) (m)."""
    ball_speed: float
    """Speed of the ball (m/s; from the previous sample)."""


@dataclasses.dataclass
class BallReport:
    """What happened to one ball in one episode."""

    ball: str
    fate: str
    exit: Optional[BallExit] = None
    crossing_radius: Optional[float] = None
    """Horizontal distance from the mug axis (m) where the ball came down through the rim
    plane, None if it never did."""

    def as_dict(self) -> dict:
        data = dataclasses.asdict(self)
        if self.exit is not None:
            data['exit'] = {k: (round(v, 4) if isinstance(v, float) else
                                [round(x, 4) for x in v] if isinstance(v, tuple) else v)
                            for k, v in data['exit'].items()}
        if self.crossing_radius is not None:
            data['crossing_radius'] = round(self.crossing_radius, 4)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> 'BallReport':
        exit_ = data.get('exit')
        if exit_ is not None:
            exit_ = BallExit(**dict(exit_, tip_offset=tuple(exit_['tip_offset'])))
        return cls(ball=data['ball'], fate=data['fate'], exit=exit_,
                   crossing_radius=data.get('crossing_radius'))


class _Ball:
    __slots__ = ('name', 'exit', 'entered', 'left_mug', 'touched_ball', 'crossing', 'place',
                 'prev_pos', 'prev_time')

    def __init__(self, name):
        self.name = name
        self.exit = None
        self.entered = False
        self.left_mug = False
        self.touched_ball = False
        self.crossing = None
        self.place = 'thermos'
        self.prev_pos = None
        self.prev_time = None


def _tilt_deg(up) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, up[2]))))


class PourTracer:
    """Follows the balls of one episode (see the module docstring); call reset() per episode."""

    def __init__(self, names: Sequence[str] = ('ball1', 'ball2'), ball_radius: float = BALL_RADIUS,
                 bore_radius: float = MUG_SHAPE.inner_radius,
                 outer_radius: float = MUG_OUTER_RADIUS):
        self.names = tuple(names)
        self.ball_radius = ball_radius
        self.bore_radius = bore_radius
        self.outer_radius = outer_radius
        self.reset()

    def reset(self) -> None:
        self._balls = [_Ball(n) for n in self.names]
        self._prev_tilt = None
        self._prev_time = None

    def update(self, time: float, tool_up, tool_pos, mug_tip, mug_axes, balls, places,
               balls_touching: bool = False) -> None:
        """One sample.  tool_up: the thermos axis (unit, world); tool_pos: the tip; mug_tip:
        the rim centre; mug_axes: the mug frame's x and y axes (world, unit); balls: centres;
        places: 'thermos' / 'mug' / 'outside' per ball; balls_touching: the balls are in
        contact now."""
        tilt = _tilt_deg(tool_up)
        rate = 0.0
        if self._prev_time is not None and time > self._prev_time:
            rate = (tilt - self._prev_tilt) / (time - self._prev_time)
        r = self.ball_radius
        for ball, pos, place in zip(self._balls, balls, places):
            if ball.place == 'thermos' and place != 'thermos' and ball.exit is None:
                speed = 0.0
                if ball.prev_pos is not None and time > ball.prev_time:
                    speed = math.dist(pos, ball.prev_pos) / (time - ball.prev_time)
                dx = [tool_pos[i] - mug_tip[i] for i in range(3)]
                offset = (sum(dx[i] * mug_axes[0][i] for i in range(3)),
                          sum(dx[i] * mug_axes[1][i] for i in range(3)))
                ball.exit = BallExit(time, tilt, rate, dx[2], offset, speed)
            if ball.exit is not None:
                if place == 'mug':
                    ball.entered = True
                elif ball.entered and place == 'outside':
                    ball.left_mug = True
                if balls_touching and not ball.entered:
                    ball.touched_ball = True
                if (ball.crossing is None and ball.prev_pos is not None and
                        ball.prev_pos[2] >= mug_tip[2] + r > pos[2]):
                    ball.crossing = math.hypot(pos[0] - mug_tip[0], pos[1] - mug_tip[1])
            ball.place = place
            ball.prev_pos = tuple(float(v) for v in pos)
            ball.prev_time = time
        self._prev_tilt, self._prev_time = tilt, time

    def report(self) -> list[BallReport]:
        """One BallReport per ball for the episode so far."""
        out = []
        for ball in self._balls:
            if ball.exit is None:
                fate = IN_THERMOS
            elif ball.place == 'mug':
                fate = IN_MUG
            elif ball.left_mug:
                fate = BOUNCED_OUT
            elif ball.touched_ball:
                fate = KNOCKED_OUT
            elif ball.crossing is None:
                fate = IN_AIR
            elif self.bore_radius - self.ball_radius <= ball.crossing <= \
                    self.outer_radius + self.ball_radius:
                fate = HIT_RIM
            elif ball.crossing < self.bore_radius:
                fate = BOUNCED_OUT
            else:
                fate = PAST_MUG
            out.append(BallReport(ball.name, fate, ball.exit, ball.crossing))
        return out
