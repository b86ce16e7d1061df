"""Scripted target sequences for PouringSim (no SCT): demos, rendering, tests and benchmarks.

A script is a policy: ``target = script(observation)`` gives the next tool target from the
measured state, or None when the script is over.  Waypoints are given relative to the mug tip
(world axes) with a tilt angle about the world x axis: a positive tilt turns the thermos
opening towards -y, i.e. towards the mug for a thermos starting on the +y side of the mug
(SimParams' default start box).  Each step moves at most ``max_translation`` and
``max_rotation_deg`` towards the waypoint, translation and rotation finishing together.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

#: A careful pour: carry the thermos upright to above the mug's +y side, tilt to 90 degrees
#: while closing in (the body swings away from the mug), then tilt slowly to 135 degrees with
#: the opening 45 mm above the rim so the balls roll out one after the other into the mug.
CAREFUL_POUR = (
    ((0.0, 0.12, 0.14), 0.0),
    ((0.0, 0.07, 0.07), 90.0),
    ((0.0, 0.025, 0.045), 95.0),
    ((0.0, 0.025, 0.045), 135.0),
)
#: Tilting where the thermos starts, far from the mug: the balls fall on the table.
TILT_EARLY = (
    ((None, None, None), 135.0),
)
#: Straight down from the start position, upright, to 0.2 m below the mug rim (through the
#: table top, which is 95 mm below the rim): the thermos hits the table.
INTO_TABLE = (
    ((None, None, -0.2), 0.0),
)


def tilt_rotation(tilt_deg: float, yaw: float = 0.0) -> np.ndarray:
    """Rotation of the thermos tip tilted by tilt_deg about world x, after a yaw about z."""
    return pin.exp3(np.array([np.deg2rad(tilt_deg), 0.0, 0.0])) @ pin.exp3(
        np.array([0.0, 0.0, yaw]))


@dataclass
class WaypointScript:
    """Follows waypoints ((dx, dy, dz) from the mug tip, tilt in degrees) one after the other.

    A None coordinate keeps the start position's value on that axis.  After the last waypoint
    the script holds it for ``hold_steps`` steps, then returns None.
    """

    waypoints: tuple = CAREFUL_POUR
    max_translation: float = 0.025
    """Largest translation per step (m)."""
    max_rotation_deg: float = 6.0
    """Largest rotation per step (deg)."""
    tolerance: float = 2e-3
    """A waypoint counts as reached within this distance (m) and angle (rad)."""
    hold_steps: int = 30
    """Steps to hold the last waypoint before the script ends."""

    def __post_init__(self):
        self.reset()

    def reset(self) -> None:
        self._index = 0
        self._held = 0
        self._start = None

    def goal(self, obs, index: int) -> pin.SE3:
        offset, tilt = self.waypoints[index]
        mug = obs.scene['mug_tip'].translation
        if self._start is None:
            self._start = obs.tool_pose.translation.copy()
        position = np.array([self._start[i] if offset[i] is None else mug[i] + offset[i]
                             for i in range(3)])
        return pin.SE3(tilt_rotation(tilt), position)

    def __call__(self, obs) -> pin.SE3 | None:
        while True:
            if self._index >= len(self.waypoints):
                if self._held >= self.hold_steps:
                    return None
                self._held += 1
                return self._last
            goal = self.goal(obs, self._index)
            pose = obs.tool_pose
            dp = goal.translation - pose.translation
            dist = float(np.linalg.norm(dp))
            w = pin.log3(pose.rotation.T @ goal.rotation)
            angle = float(np.linalg.norm(w))
            if dist < self.tolerance and angle < self.tolerance:
                self._index += 1
                self._last = goal
                continue
            f = min(1.0, self.max_translation / max(dist, 1e-12),
                    np.deg2rad(self.max_rotation_deg) / max(angle, 1e-12))
            self._last = goal
            return pin.SE3(pose.rotation @ pin.exp3(w * f), pose.translation + dp * f)


SCRIPTS = {
    'pour': lambda: WaypointScript(CAREFUL_POUR, max_rotation_deg=3.0),
    'tilt-early': lambda: WaypointScript(TILT_EARLY, max_rotation_deg=10.0, hold_steps=20),
    'table': lambda: WaypointScript(INTO_TABLE, hold_steps=5),
}


def run_script(sim, script, seed: int | None = None, max_steps: int = 400, on_step=None):
    """Reset `sim` (seed) and play `script` until it ends or the episode ends.

    on_step(obs) is called after the reset and after every step.  Returns the last observation.
    """
    obs = sim.reset(seed)
    script.reset()
    if on_step:
        on_step(obs)
    for _ in range(max_steps):
        if obs.done:
            break
        target = script(obs)
        if target is None:
            break
        obs = sim.step(target)
        if on_step:
            on_step(obs)
    return obs


@dataclass
class SctPourScript:
    """A scripted policy for the pouring SCT: 3-D actions from the SCT observation.

    In Translational and Tilt it heads straight for `goal` (the thermos-tip position in the
    mug-tip frame, e.g. a point of the template's pour ring) at up to `speed` (1 = a full
    action) per axis;
    in Pour it tilts towards the mug with the input `tilt` (the scalar projection, 1 = the
    template's full tilt rate) while holding the z input `z`.  Used to map the envelope of safe
    pours (bench/pour_envelope.py) and to test the path from actions to ball fates.
    """

    goal: tuple = (0.0, 0.025, 0.07)
    tilt: float = 1.0
    z: float = 0.0
    step_translation: float = 0.025
    """The template's translation per step at a unit input (m)."""
    speed: float = 1.0
    """Largest input per axis while heading for the goal (0-1]."""

    def __call__(self, observation, state: str) -> np.ndarray:
        o = np.asarray(observation, dtype=float)
        if state != 'pour':
            return np.clip((np.asarray(self.goal) - o[:3]) / self.step_translation,
                           -self.speed, self.speed)
        h = -o[:2] / max(float(np.linalg.norm(o[:2])), 1e-9)
        return np.array([h[0] * self.tilt, h[1] * self.tilt, self.z])
