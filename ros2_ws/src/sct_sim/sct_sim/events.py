"""Episode events of the pouring scene, measured from the MuJoCo state after each control tick.

- **collision**: a collision geom of the arm or its tool (gripper, thermos) is in contact with the
  table or the mug.
- **spill**: a ball is in neither the thermos nor the mug and either touches the table or the
  floor, or has fallen below the mug rim outside the mug (its top below the rim plane), or has
  been out of both containers for longer than ``spill_timeout`` (e.g. it came to rest on the
  mug's rim or on the gripper).
- **success**: both balls have been inside the mug for ``success_hold`` seconds without a break.

"Inside" a container means the ball centre lies in the container's bore: closer to the axis than
the bore radius, above the inner floor (less a small tolerance) and not above the opening.  A
ball on its way from the thermos to the mug is in neither, which is not yet a spill.

Contacts are read once per control tick (every 10 ms by default), from the contact list MuJoCo
computed for the last physics step of the tick.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sct_sim.scene import BALL_RADIUS, MUG_SHAPE, THERMOS_SHAPE, ContainerShape, SceneIndex

#: Where a ball can be.
IN_THERMOS, IN_MUG, OUTSIDE = 'thermos', 'mug', 'outside'


@dataclass
class EventParams:
    """Thresholds of the event detection."""

    success_hold: float = 0.3
    """Time both balls must stay inside the mug before success is declared (s)."""
    spill_timeout: float = 1.0
    """Longest time a ball may be outside both containers without touching down (s)."""
    floor_tolerance: float = 0.005
    """A ball centre this far below a container's inner floor still counts as inside (m)."""

    def __post_init__(self):
        for name in ('success_hold', 'spill_timeout', 'floor_tolerance'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')


@dataclass
class EventFlags:
    """Event flags after a tick, with a human-readable description of what set them."""

    success: bool = False
    spill: bool = False
    collision: bool = False
    detail: str = ''

    @property
    def terminal(self) -> bool:
        return self.success or self.spill or self.collision


def inside(shape: ContainerShape, xpos, xmat, points, floor_tolerance: float) -> np.ndarray:
    """For each row of `points` (world), whether it lies in the bore of a container whose body
    pose is xpos / xmat (MuJoCo's row-major rotation matrix)."""
    local = (np.asarray(points, float).reshape(-1, 3) - xpos) @ np.reshape(xmat, (3, 3))
    radial2 = local[:, 0] ** 2 + local[:, 1] ** 2
    z = local[:, 2]
    return ((radial2 < shape.inner_radius ** 2) & (z >= shape.bottom - floor_tolerance)
            & (z <= shape.height))


class EventMonitor:
    """Tracks the balls and the contacts over an episode (call reset(), then update() per tick)."""

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, params: EventParams | None = None,
                 thermos: ContainerShape = THERMOS_SHAPE, mug: ContainerShape = MUG_SHAPE):
        self.model = model
        self.index = index
        self.params = params or EventParams()
        self.thermos = thermos
        self.mug = mug
        self._ball_names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
                            for b in index.ball_bodies]
        self.reset()

    def reset(self) -> None:
        """Forget the history (time in the mug, time outside) at the start of an episode."""
        self.time_in_mug = 0.0
        self.time_outside = [0.0] * len(self.index.ball_bodies)
        self.ball_places = [IN_THERMOS] * len(self.index.ball_bodies)

    def _body_name(self, geom: int) -> str:
        return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY,
                                 int(self.index.geom_body[geom]))

    def places(self, data: mujoco.MjData) -> list[str]:
        """Where each ball is now (IN_THERMOS, IN_MUG or OUTSIDE)."""
        ix = self.index
        tol = self.params.floor_tolerance
        balls = data.xpos[ix.ball_bodies]
        in_thermos = inside(self.thermos, data.xpos[ix.thermos_body],
                            data.xmat[ix.thermos_body], balls, tol)
        in_mug = inside(self.mug, data.xpos[ix.mug_body], data.xmat[ix.mug_body], balls, tol)
        return [IN_THERMOS if t else (IN_MUG if m else OUTSIDE)
                for t, m in zip(in_thermos.tolist(), in_mug.tolist())]

    def update(self, data: mujoco.MjData, dt: float) -> EventFlags:
        """Update the trackers after `dt` seconds of physics; returns the flags now."""
        ix = self.index
        flags = EventFlags()
        details = []
        n = data.ncon
        if n:
            pairs = data.contact.geom[:n]
            g1, g2 = pairs[:, 0], pairs[:, 1]
            hit = (ix.geom_is_robot[g1] & ix.geom_is_obstacle[g2]) | (
                ix.geom_is_robot[g2] & ix.geom_is_obstacle[g1])
            if hit.any():
                flags.collision = True
                k = int(np.flatnonzero(hit)[0])
                a, b = int(g1[k]), int(g2[k])
                if not ix.geom_is_robot[a]:
                    a, b = b, a
                details.append(f'{self._body_name(a)} touched {self._body_name(b)}')

        places = self.places(data)
        self.ball_places = places
        rim_z = data.site_xpos[ix.mug_tip][2]
        for i, place in enumerate(places):
            if place != OUTSIDE:
                self.time_outside[i] = 0.0
                continue
            self.time_outside[i] += dt
            grounded = False
            if n:
                ball = ix.ball_geoms[i]
                grounded = bool(np.any(((g1 == ball) & ix.geom_is_ground[g2])
                                       | ((g2 == ball) & ix.geom_is_ground[g1])))
            name = self._ball_names[i]
            if grounded:
                flags.spill = True
                details.append(f'{name} landed outside the mug')
            elif data.xpos[ix.ball_bodies[i]][2] + BALL_RADIUS < rim_z:
                flags.spill = True
                details.append(f'{name} fell past the mug')
            elif self.time_outside[i] > self.params.spill_timeout:
                flags.spill = True
                details.append(f'{name} out of both containers for '
                               f'{self.time_outside[i]:.2f} s')

        if places.count(IN_MUG) == len(places):
            self.time_in_mug += dt
            if self.time_in_mug >= self.params.success_hold - 1e-9:
                flags.success = True
                details.append('both balls in the mug')
        else:
            self.time_in_mug = 0.0
        flags.detail = '; '.join(details)
        return flags
