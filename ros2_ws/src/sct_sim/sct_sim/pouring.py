"""The pouring simulation: MuJoCo scene + Cartesian controller + events, one RL step at a time.

``PouringSim.reset(seed)`` draws a mug position on the table and an upright thermos start pose
near it from an explicit ``numpy.random.Generator``, puts the arm there with an IK solve, drops
the two balls into the thermos and lets them settle.  ``PouringSim.step(target)`` runs
``ticks_per_step`` controller ticks (100 Hz) towards the target tool pose, each tick being
``1 / (control_rate * timestep)`` physics steps, and reports the measured tool pose, the scene
frames and the episode events.  Same seed and same targets give the same episode, bit for bit.

All poses are pinocchio SE3 in the world frame, which is the robot base frame.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin
from sct_core import Events, uses_sct

from sct_sim import robot as robot_mod
from sct_sim import scene as scene_mod
from sct_sim.controller import CartesianController, ControllerParams, TargetCheck
from sct_sim.events import EventFlags, EventMonitor, EventParams
from sct_sim.pour_trace import PourTracer
from sct_sim.safety_filter import ClearanceFilter, ClearanceParams, ClearanceReport


def _sim_clearance() -> ClearanceParams:
    # In the simulation the SCT guards the thermos itself: the filter guards the arm and the
    # thermos's mount, so the conditions without SCT can still hit the table with the thermos.
    return ClearanceParams(margin=0.01, unguarded=(scene_mod.THERMOS_BODY,))


@dataclass
class SimParams:
    """Parameters of the pouring simulation."""

    timestep: float = 0.001
    """Physics time step (s)."""
    control_rate: float = 100.0
    """Controller ticks per second (Hz); 1 / (control_rate * timestep) must be an integer."""
    ticks_per_step: int = 10
    """Controller ticks per RL step (10 ticks of 10 ms: one step is 0.1 s)."""
    max_steps: int = 150
    """Steps after which an episode ends with a timeout (0: no limit)."""
    mug_center: tuple = (0.72, 0.0)
    """Centre of the box the mug's (x, y) position is drawn from, on the table (m)."""
    mug_range: tuple = (0.06, 0.08)
    """Half-widths of that box in x and y (m); (0, 0) places the mug at mug_center."""
    mug_yaw_range: float = 0.0
    """The mug's rotation about z is drawn from [-mug_yaw_range, mug_yaw_range] (rad)."""
    start_offset_low: tuple = (-0.08, 0.25, 0.18)
    """Lower corner of the box the thermos-tip start position is drawn from, relative to the
    mug tip in world axes (m): by default on the +y side of the mug, 0.3-0.46 m away, with
    the upright thermos's bottom 125-225 mm above the table."""
    start_offset_high: tuple = (0.08, 0.35, 0.28)
    """Upper corner of that box (m)."""
    start_yaw_range: float = 0.0
    """The upright thermos's start rotation about z is drawn from +-start_yaw_range (rad); at 0
    the thermos-tip frame starts parallel to the world frame."""
    start_tilt_deg: float = 0.0
    """The thermos starts tilted by this angle (deg) about world x, its opening turned towards
    -y (towards the mug from the default start box); 0: upright.  Below 90, where the balls
    start to roll out.  For diagnoses that start an episode near a pour."""
    settle_time: float = 0.3
    """Physics time after a reset, with the arm holding still, for the balls to settle (s)."""
    mug_friction: float | None = None
    """Sliding friction between a ball and the mug; None keeps the model's (0.3, see
    pouring_scene.xml).  For studies of how the contact model decides spills."""
    thermos_friction: float | None = None
    """Sliding friction between a ball and the thermos; None keeps the model's (0.3)."""
    ball_restitution: float | None = None
    """The balls' coefficient of restitution in (0, 1): their direct solref keeps its stiffness
    and takes the damping that gives it (MuJoCo's modelling guide, "Restitution"); None keeps
    the model's (-80000, -28), about 0.85 as a ping-pong ball's.  For studies of how the
    bounce decides pours."""
    spill_ends_episode: bool = True
    """A spill ends the episode (True), or the episode runs on to a collision or the step limit
    and ends there as a spill (False: a spilled episode cannot succeed any more).  The paper
    ends an episode early only on a collision ("In the event of collision with the table or
    target mug, the episode is terminated", Section VI); a spill that ends the episode lets a
    learner stop an episode whose future it values below zero (the entropy term of SAC's soft
    value).  For studies of how the end of an episode decides what is learned."""
    mug_scale: float = 1.0
    """The mug widened by this factor about its axis (sct_sim.scene.scale_mug: the bore, the
    bottom, the handle's place; heights stay); 1 is the scene's 70 mm bore.  For studies of
    how the mug's width decides pours; the pouring template's mug numbers (mug_radius,
    pour_offset, ...) do not follow it, and the in-process env refuses a template whose radii
    around the mug lie inside the widened wall (sct_sim.env.check_template_clears_mug)."""
    scene_draws: int = 20
    """Scenes drawn at most per reset until the arm reaches the thermos start (a start out of
    reach is drawn again; ValueError after this many in a row)."""
    events: EventParams = field(default_factory=EventParams)
    """Thresholds of the success and spill detection."""
    controller: ControllerParams = field(default_factory=ControllerParams)
    """Controller parameters; its control_rate is replaced by this object's control_rate."""
    clearance: ClearanceParams | None = field(default_factory=_sim_clearance)
    """Clearance filter of the commanded arm configuration against the table and the mug
    (sct_sim.safety_filter); None: no filter.  By default it guards the arm and the thermos's
    mount and leaves the thermos to the SCT; the baseline conditions run without it
    (sim_params_for)."""

    def __post_init__(self):
        if not 0 < self.timestep <= 0.01:
            raise ValueError(f'timestep must be in (0, 0.01] s, got {self.timestep}')
        if not self.control_rate > 0:
            raise ValueError(f'control_rate must be > 0, got {self.control_rate}')
        substeps = 1.0 / (self.control_rate * self.timestep)
        if abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
            raise ValueError(f'1 / (control_rate * timestep) must be a whole number, got '
                             f'{substeps} (control_rate {self.control_rate}, timestep '
                             f'{self.timestep})')
        if int(self.ticks_per_step) < 1 or int(self.ticks_per_step) != self.ticks_per_step:
            raise ValueError(f'ticks_per_step must be an integer >= 1, got {self.ticks_per_step}')
        if int(self.max_steps) < 0 or int(self.max_steps) != self.max_steps:
            raise ValueError(f'max_steps must be an integer >= 0, got {self.max_steps}')
        if int(self.scene_draws) < 1 or int(self.scene_draws) != self.scene_draws:
            raise ValueError(f'scene_draws must be an integer >= 1, got {self.scene_draws}')
        for name, n in (('mug_center', 2), ('mug_range', 2), ('start_offset_low', 3),
                        ('start_offset_high', 3)):
            value = getattr(self, name)
            if len(value) != n or not all(np.isfinite(value)):
                raise ValueError(f'{name} must be {n} finite numbers, got {value!r}')
        if min(self.mug_range) < 0:
            raise ValueError(f'mug_range must be >= 0, got {self.mug_range}')
        if any(lo > hi for lo, hi in zip(self.start_offset_low, self.start_offset_high)):
            raise ValueError(f'start_offset_low {self.start_offset_low} exceeds '
                             f'start_offset_high {self.start_offset_high}')
        for name in ('mug_yaw_range', 'start_yaw_range', 'settle_time'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')
        if not 0.0 <= self.start_tilt_deg < 90.0:
            raise ValueError(f'start_tilt_deg must be in [0, 90) (the balls roll out from about '
                             f'90 degrees), got {self.start_tilt_deg!r}')
        if not (np.isfinite(self.mug_scale) and 0.6 <= self.mug_scale <= 3.0):
            raise ValueError(f'mug_scale must be in [0.6, 3] (the balls fit the bore, the mug '
                             f'the table), got {self.mug_scale!r}')
        if not isinstance(self.spill_ends_episode, (bool, np.bool_)):
            raise ValueError(f'spill_ends_episode must be true or false, got '
                             f'{self.spill_ends_episode!r}')
        e = self.ball_restitution
        if e is not None and not (np.isfinite(e) and 0.0 < e < 1.0):
            raise ValueError(f'ball_restitution must be a number in (0, 1) or None, got {e!r}')
        for name in ('mug_friction', 'thermos_friction'):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a number > 0 or None, got {value!r}')

    @property
    def substeps(self) -> int:
        """Physics steps per controller tick."""
        return int(round(1.0 / (self.control_rate * self.timestep)))

    @property
    def step_duration(self) -> float:
        """Simulated time of one RL step (s)."""
        return self.ticks_per_step / self.control_rate


def sim_params_for(condition: str, **fields) -> SimParams:
    """The simulation of an experimental condition, with `fields` of SimParams changed.

    The SCT conditions run with the clearance filter guarding the arm and the thermos's mount
    (the template keeps the thermos off the table and the mug and knows nothing of the arm).
    The baselines run without it (``clearance`` None), as the paper's do: they explore
    unconstrained, and an arm that touches the table or the mug ends the episode as a
    collision.  With the filter, a baseline policy that pressed the wrist towards the table
    was held there without a collision and without reward, step after step, until the step
    limit: a resting place the paper's baselines never had (bench/README.md, "Fig. 5").
    The baselines' controller also takes a target beyond the arm's reach to the nearest
    reachable pose (``ControllerParams.beyond_reach`` 'nearest') where the SCT conditions'
    refuses it and holds the previous one: nothing in the baselines' 6-D twist keeps a target
    inside the reach shell, and an RL-Shaped policy pushing past it stood still, without
    reward, until the step limit (bench/README.md, "Fig. 5").  ``clearance`` and
    ``controller`` in `fields` decide for either kind.
    """
    if not uses_sct(condition):
        fields.setdefault('clearance', None)
        fields.setdefault('controller', ControllerParams(beyond_reach='nearest'))
    return SimParams(**fields)


@dataclass
class SimObservation:
    """The measured state after a reset or a step."""

    tool_pose: pin.SE3
    """Thermos tip in the world (robot base) frame."""
    scene: dict
    """Scene frames in the world frame: "mug_tip" (centre of the mug rim)."""
    q: np.ndarray
    """Arm joint positions (rad, 7)."""
    dq: np.ndarray
    """Arm joint velocities (rad/s, 7)."""
    tau: np.ndarray
    """Arm joint torques from the servos including gravity compensation (N m, 7)."""
    events: Events
    """Event flags (success, spill, collision, timeout)."""
    detail: str
    """What set the event flags, or why a target was refused; empty when nothing happened."""
    step: int
    """Steps taken in this episode (0 after a reset)."""
    time: float
    """Simulated time since the reset (s)."""
    balls: np.ndarray
    """Ball centre positions in the world frame (2 x 3, m)."""
    ball_places: tuple
    """Where each ball is: 'thermos', 'mug' or 'outside'."""
    target_rejected: bool = False
    """True when this step's target was refused (out of reach) and the previous one was held."""
    balls_report: tuple = ()
    """Once the episode ended: where each ball left the thermos and where it went
    (:class:`sct_sim.pour_trace.BallReport`); empty while it runs."""
    clearance: ClearanceReport = field(default_factory=ClearanceReport)
    """What the clearance filter did in this step's ticks (the most severe action, the ticks
    it acted in); its describe() is also in `detail` when it acted."""

    @property
    def done(self) -> bool:
        """True once the episode ended (success, spill, collision or timeout)."""
        e = self.events
        return e.success or e.spill or e.collision or e.timeout


def _rot_z(angle: float) -> np.ndarray:
    return pin.exp3(np.array([0.0, 0.0, angle]))


def _se3(xmat, xpos) -> pin.SE3:
    return pin.SE3(np.array(xmat, dtype=float).reshape(3, 3), np.array(xpos, dtype=float))


class PouringSim:
    """The pouring task in MuJoCo (ROS-free).  See the module docstring."""

    def __init__(self, params: SimParams | None = None, rng: np.random.Generator | None = None):
        self.params = params or SimParams()
        self.rng = rng if rng is not None else np.random.default_rng()
        self.unreachable_draws = 0
        """Scenes drawn again since this sim was made because the arm could not reach the start."""
        self.scene_redraws = 0
        """Scenes drawn again in the last reset (0: its first draw was reachable)."""
        spec = scene_mod.build_spec()
        spec.option.timestep = self.params.timestep
        scene_mod.scale_mug(spec, self.params.mug_scale)
        self.model = spec.compile()
        self.index = scene_mod.SceneIndex(self.model)
        self._set_ball_friction()
        self._set_ball_restitution()
        self.data = mujoco.MjData(self.model)
        self.kinematics = robot_mod.build_pinocchio_model(
            robot_mod.tool_placement_from_mujoco(self.model))
        ctrl_params = dataclasses.replace(self.params.controller,
                                          control_rate=self.params.control_rate)
        ix = self.index
        self.obstacles = scene_mod.scene_obstacles(self.model)
        """The table, mug and floor as the clearance filter describes them."""
        self.clearance = None
        if self.params.clearance is not None:
            self.clearance = ClearanceFilter.for_iiwa14(
                self.kinematics, self.obstacles, self.params.clearance,
                period=1.0 / self.params.control_rate)
        self.controller = CartesianController(self.kinematics, ix.kp, ix.kv, ix.ctrl_range,
                                              ctrl_params, clearance=self.clearance)
        self._clearance_step = ClearanceReport()
        bore = scene_mod.mug_shape(self.params.mug_scale)
        self.monitor = EventMonitor(self.model, ix, self.params.events, mug=bore)
        self.tracer = PourTracer(scene_mod.BALL_BODIES, bore_radius=bore.inner_radius,
                                 outer_radius=self.obstacles.mug_radius)
        self._mug_tip_local = pin.SE3(
            _rot_from_quat(self.model.site_quat[ix.mug_tip]), self.model.site_pos[ix.mug_tip].copy())
        self._tick_dt = 1.0 / self.params.control_rate
        self._step = 0
        self._ticks_in_step = 0
        self._target_check = TargetCheck(True)
        self._time = 0.0
        self._events = Events()
        self._detail = ''
        self._done = True
        self._last = None
        self.total_time = 0.0
        """Simulated time since this object was made, over all episodes and settling (s)."""
        self.mug_pose = pin.SE3.Identity()
        self.start_pose = pin.SE3.Identity()

    def _set_ball_friction(self) -> None:
        """Apply mug_friction / thermos_friction.  MuJoCo uses the larger of the two geoms'
        sliding friction, so the balls take the smallest value and each container its own."""
        p, m, ix = self.params, self.model, self.index
        mug, thermos = p.mug_friction, p.thermos_friction
        if mug is None and thermos is None:
            return
        thermos_geoms = [g for g in ix.robot_geoms if m.geom_bodyid[g] == ix.thermos_body]
        for geoms, value in ((ix.mug_geoms, mug), (thermos_geoms, thermos)):
            if value is not None:
                m.geom_friction[geoms, 0] = value
        values = [v for v in (mug, thermos) if v is not None]
        own = float(m.geom_friction[ix.ball_geoms[0], 0])
        m.geom_friction[ix.ball_geoms, 0] = min(values + [own])

    def _set_ball_restitution(self) -> None:
        """Apply ball_restitution: for a direct solref (-stiffness, -damping) restitution e
        takes the damping 2 zeta sqrt(stiffness), zeta = -ln e / sqrt(pi^2 + ln^2 e)."""
        e = self.params.ball_restitution
        if e is None:
            return
        geoms = self.index.ball_geoms
        stiffness = -float(self.model.geom_solref[geoms[0], 0])
        if not stiffness > 0:
            raise ValueError(f'ball_restitution {e} needs the balls\' direct solref (-stiffness, '
                             f'-damping); the model has solref '
                             f'{self.model.geom_solref[geoms[0]].tolist()}')
        zeta = -math.log(e) / math.hypot(math.pi, math.log(e))
        self.model.geom_solref[geoms, 1] = -2.0 * zeta * math.sqrt(stiffness)

    # ------------------------------------------------------------------ episode
    def sample_scene(self) -> tuple[pin.SE3, pin.SE3]:
        """Draw (mug body pose, thermos-tip start pose) from the generator."""
        p = self.params
        rng = self.rng
        centre = np.asarray(p.mug_center, float)
        half = np.asarray(p.mug_range, float)
        xy = centre + rng.uniform(-1.0, 1.0, 2) * half
        mug_yaw = rng.uniform(-p.mug_yaw_range, p.mug_yaw_range) if p.mug_yaw_range else 0.0
        offset = rng.uniform(np.asarray(p.start_offset_low, float),
                             np.asarray(p.start_offset_high, float))
        start_yaw = rng.uniform(-p.start_yaw_range, p.start_yaw_range) if p.start_yaw_range else 0.0
        mug = pin.SE3(_rot_z(mug_yaw), np.array([xy[0], xy[1], 0.0]))
        mug_tip = mug * self._mug_tip_local
        tilt = pin.exp3(np.array([np.radians(p.start_tilt_deg), 0.0, 0.0]))
        start = pin.SE3(tilt @ _rot_z(start_yaw), mug_tip.translation + offset)
        return mug, start

    def _draw_reachable_scene(self) -> tuple[pin.SE3, pin.SE3, np.ndarray]:
        """Draw scenes until the arm reaches the start pose: (mug, start, arm configuration).

        A box that reaches past the arm's workspace in a corner then costs a redraw there, not
        the run; the draws come from the same generator, so a seed still gives one scene.
        ValueError naming the boxes after `scene_draws` unreachable draws in a row."""
        p = self.params
        d, ix = self.data, self.index
        for redraws in range(p.scene_draws):
            mug, start = self.sample_scene()
            d.mocap_pos[ix.mug_mocap] = mug.translation
            d.mocap_quat[ix.mug_mocap] = pin.Quaternion(mug.rotation).coeffs()[[3, 0, 1, 2]]
            if self.clearance is not None:
                self.clearance.set_mug_pose(mug)
            q0, err = self.controller.solve(start, robot_mod.READY)
            if err <= 1e-6:
                self.scene_redraws = redraws
                return mug, start, q0
            self.unreachable_draws += 1
        raise ValueError(
            f'{p.scene_draws} scenes drawn in a row put the thermos start out of the arm\'s '
            f'reach (the last at {start.translation.round(3).tolist()}, IK error {err:.2e}); '
            f'check start_offset_low {list(p.start_offset_low)}, start_offset_high '
            f'{list(p.start_offset_high)}, mug_center {list(p.mug_center)} and mug_range '
            f'{list(p.mug_range)}')

    def reset(self, seed: int | None = None) -> SimObservation:
        """Start an episode; `seed` reseeds the generator (None keeps it running)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        m, d, ix = self.model, self.data, self.index
        mujoco.mj_resetData(m, d)
        mug, start, q0 = self._draw_reachable_scene()
        d.qpos[ix.arm_qpos] = q0
        d.qvel[:] = 0.0
        d.ctrl[ix.arm_actuators] = q0
        mujoco.mj_kinematics(m, d)
        self._place_balls()
        mujoco.mj_forward(m, d)
        self.controller.reset(q0)
        self.mug_pose = mug
        self.start_pose = start
        self.monitor.reset()
        settle_ticks = int(round(self.params.settle_time * self.params.control_rate))
        for _ in range(settle_ticks):
            self._tick()
        self.monitor.reset()
        self.tracer.reset()
        self._step = 0
        self._ticks_in_step = 0
        self._target_check = TargetCheck(True)
        self._time = 0.0
        self._events = Events()
        self._detail = ''
        self._done = False
        self._spilled = ''
        """What set the spill flag, while a spilled episode runs on (spill_ends_episode False)."""
        self._clearance_step = self.controller.clearance_report
        self._last = self._observe(False)
        return self._last

    # ------------------------------------------------------------------ playback
    def pose_scene(self, q, mug_tip: pin.SE3) -> None:
        """Playback of a recorded motion: the arm at joint positions q, the mug with its tip at
        `mug_tip`, the balls resting in the thermos.  No controller runs in playback."""
        q = self._joint_positions(q)
        m, d, ix = self.model, self.data, self.index
        mujoco.mj_resetData(m, d)
        mug = mug_tip * self._mug_tip_local.inverse()
        d.mocap_pos[ix.mug_mocap] = mug.translation
        d.mocap_quat[ix.mug_mocap] = pin.Quaternion(mug.rotation).coeffs()[[3, 0, 1, 2]]
        self.mug_pose = mug
        d.qpos[ix.arm_qpos] = q
        d.ctrl[ix.arm_actuators] = q
        mujoco.mj_kinematics(m, d)
        self._place_balls()
        mujoco.mj_forward(m, d)

    def follow_joints(self, q, ticks: int) -> None:
        """Playback: move the arm along a straight line in joint space to q in `ticks`
        controller ticks, the balls simulated along (contacts with a kinematically moved
        arm; the arm's own dynamics do not run)."""
        q = self._joint_positions(q)
        if ticks < 1:
            raise ValueError(f'ticks must be >= 1, got {ticks}')
        m, d, ix = self.model, self.data, self.index
        n = ticks * self.params.substeps
        q0 = d.qpos[ix.arm_qpos].copy()
        velocity = (q - q0) / (n * m.opt.timestep)
        for k in range(n):
            # Each physics step starts on the line; its integration moves the arm 1/n along.
            d.qpos[ix.arm_qpos] = q0 + (q - q0) * (k / n)
            d.qvel[ix.arm_qvel] = velocity
            d.ctrl[ix.arm_actuators] = q
            mujoco.mj_step(m, d)
        d.qpos[ix.arm_qpos] = q

    def _joint_positions(self, q) -> np.ndarray:
        q = np.asarray(q, float)
        if q.shape != (len(self.index.arm_qpos),) or not np.all(np.isfinite(q)):
            raise ValueError(f'joint positions must be {len(self.index.arm_qpos)} finite '
                             f'values, got {q!r}')
        return q

    def _place_balls(self) -> None:
        """Stack the two balls on the thermos floor (the bore is too narrow for them side by side)."""
        d, ix = self.data, self.index
        shape, r = scene_mod.THERMOS_SHAPE, scene_mod.BALL_RADIUS
        lateral = shape.inner_radius - r - 0.001
        rise = np.sqrt((2 * r) ** 2 - (2 * lateral) ** 2) + 0.002
        local = [np.array([lateral, 0.0, shape.bottom + r + 0.001]),
                 np.array([-lateral, 0.0, shape.bottom + r + 0.001 + rise])]
        body = _se3(d.xmat[ix.thermos_body], d.xpos[ix.thermos_body])
        for adr_q, adr_v, p_local in zip(ix.ball_qpos, ix.ball_qvel, local):
            d.qpos[adr_q:adr_q + 3] = body.act(p_local)
            d.qpos[adr_q + 3:adr_q + 7] = (1.0, 0.0, 0.0, 0.0)
            d.qvel[adr_v:adr_v + 6] = 0.0

    def _tick(self) -> EventFlags:
        m, d, ix = self.model, self.data, self.index
        controller = self.controller
        d.ctrl[ix.arm_actuators] = controller.tick(d.qpos[ix.arm_qpos])
        if controller.clearance is not None:
            self._clearance_step = self._clearance_step.merge(controller.clearance_report)
        mujoco.mj_step(m, d, nstep=self.params.substeps)
        self.total_time += self._tick_dt
        flags = self.monitor.update(d, self._tick_dt)
        self._trace()
        return flags

    def _trace(self) -> None:
        d, ix = self.data, self.index
        tip = d.site_xmat[ix.thermos_tip]
        mug = d.site_xmat[ix.mug_tip]
        self.tracer.update(self._time, (tip[2], tip[5], tip[8]), d.site_xpos[ix.thermos_tip],
                           d.site_xpos[ix.mug_tip], ((mug[0], mug[3], mug[6]),
                                                     (mug[1], mug[4], mug[7])),
                           [d.xpos[b] for b in ix.ball_bodies], self.monitor.ball_places,
                           self.monitor.balls_touching)

    def step(self, target: pin.SE3 | None = None) -> SimObservation:
        """Run one RL step (``ticks_per_step`` ticks) towards the target tool pose (world frame).

        None keeps the previous target.  Raises ValueError for a NaN/inf or non-rotation
        target.  A target out of the arm's reach is refused, the arm keeping the previous
        target, or moved into it (``ControllerParams.beyond_reach``); the observation's detail
        says which.  After the episode ended the sim holds: no physics runs,
        the step counter still advances and the final state is reported again.
        """
        self.begin_step(target)
        return self.advance(self.params.ticks_per_step)

    def begin_step(self, target: pin.SE3 | None = None) -> TargetCheck:
        """Start the next step: count it and command its target (see step()).

        step() is begin_step() then advance(ticks_per_step); the real-time node calls
        begin_step() for every target it receives and advance(1) on its control timer.
        """
        if self._last is None:
            raise ValueError('step() before the first reset()')
        check = TargetCheck(True)
        if not self._done and target is not None:
            check = self.controller.set_target(target, duration=self.params.step_duration)
        self._step += 1
        self._ticks_in_step = 0
        self._target_check = check
        self._clearance_step = ClearanceReport()
        return check

    def advance(self, ticks: int = 1) -> SimObservation:
        """Run up to `ticks` controller ticks of the current step; stops at a terminal event.

        A step reaching ``max_steps`` ends with a timeout once its ``ticks_per_step`` ticks
        have run.  After the end of the episode no physics runs.
        """
        if self._last is None:
            raise ValueError('advance() before the first reset()')
        p = self.params
        if self._done:
            self._last = dataclasses.replace(self._last, step=self._step,
                                             detail=self._detail or 'episode over: holding')
            return self._last
        flags = EventFlags()
        for _ in range(int(ticks)):
            flags = self._tick()
            if not p.spill_ends_episode and (flags.spill or self._spilled):
                # The episode runs on; the first spill is kept for its end, and it can no
                # longer succeed (a ball is out).
                self._spilled = self._spilled or flags.detail
                flags.spill = flags.success = False
                if not flags.collision:
                    flags.detail = ''
            self._time += self._tick_dt
            self._ticks_in_step += 1
            if flags.terminal:
                break
        timeout = (bool(p.max_steps) and self._step >= p.max_steps and not flags.terminal
                   and self._ticks_in_step >= p.ticks_per_step)
        ended = flags.terminal or timeout
        spilled = bool(self._spilled) and ended
        self._events = Events(success=flags.success, collision=flags.collision,
                              spill=flags.spill or spilled, timeout=timeout)
        details = [flags.detail] if flags.detail else []
        if spilled and self._spilled != flags.detail:
            details.insert(0, self._spilled)
        if timeout:
            details.append(f'step limit {p.max_steps} reached')
        if self._target_check.reason:
            details.append(self._target_check.reason)
        if self._clearance_step.active:
            details.append(self._clearance_step.describe())
        self._detail = '; '.join(details)
        self._done = ended
        self._last = self._observe(not self._target_check.accepted)
        if self._done:
            self._last = dataclasses.replace(self._last, balls_report=tuple(self.tracer.report()))
        return self._last

    def observation(self) -> SimObservation:
        """The last observation (after the last reset, step or advance)."""
        if self._last is None:
            raise ValueError('observation() before the first reset()')
        return self._last

    # ------------------------------------------------------------------ measurements
    @property
    def done(self) -> bool:
        return self._done

    @property
    def step_count(self) -> int:
        return self._step

    def tool_pose(self) -> pin.SE3:
        """Thermos-tip pose from the measured joints (pinocchio, same as MuJoCo's site)."""
        return self.controller.forward(self.data.qpos[self.index.arm_qpos])

    def mug_tip_pose(self) -> pin.SE3:
        return self.mug_pose * self._mug_tip_local

    def _observe(self, rejected: bool) -> SimObservation:
        d, ix = self.data, self.index
        balls = np.array([d.xpos[b] for b in ix.ball_bodies])
        # Ball positions after the last physics step (xpos lags qpos by one step).
        for i, adr in enumerate(ix.ball_qpos):
            balls[i] = d.qpos[adr:adr + 3]
        return SimObservation(
            tool_pose=self.tool_pose(),
            scene={scene_mod.MUG_TIP_SITE: self.mug_tip_pose()},
            q=d.qpos[ix.arm_qpos].copy(),
            dq=d.qvel[ix.arm_qvel].copy(),
            tau=d.qfrc_actuator[ix.arm_qvel].copy(),
            events=self._events,
            detail=self._detail,
            step=self._step,
            time=self._time,
            balls=balls,
            ball_places=tuple(self.monitor.ball_places),
            target_rejected=rejected,
            clearance=self._clearance_step,
        )


def _rot_from_quat(quat_wxyz) -> np.ndarray:
    w, x, y, z = (float(v) for v in quat_wxyz)
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
