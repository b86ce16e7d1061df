"""Cartesian position controller: damped least-squares IK with pinocchio feeding joint servos.

Every control tick (100 Hz by default) the controller

1. moves a *reference* tool pose a little along the straight line (translation) and the geodesic
   (rotation) from where it is towards the commanded target.  A target given with a duration is
   reached at the end of that duration (one RL step); the speed never exceeds
   ``max_linear_speed`` / ``max_angular_speed``.  Translation and rotation take the same number
   of ticks (the slower one sets it), so every reference pose lies on the way between the pose
   the move started from and the target: a position is never paired with an orientation from
   another part of the way;
2. runs a few damped least-squares iterations from the *reference* joint configuration q_ref
   towards that pose (pinocchio frame Jacobian in the tool frame, error log6, as in pinocchio's
   inverse-kinematics example), with the redundant degree of freedom pulled towards a posture in
   the null space of the task;
3. limits the joint step to ``velocity_scale`` times the joint velocity limits (scaling the whole
   step, so the direction is kept), clamps q_ref into the joint range minus a margin, and keeps it
   within ``max_servo_error`` of the measured joints;
4. with a clearance filter (:class:`sct_sim.safety_filter.ClearanceFilter`), shortens or holds
   a step that would bring the arm closer than its margin to the table or the mug;
5. returns the servo set-points q_ref + (kv / kp) dq_ref: with MuJoCo's position servos
   (force kp (ctrl - q) - kv dq) this is kp (q_ref - q) + kv (dq_ref - dq), a PD law with velocity
   feed-forward.  Gravity compensation is done by the servos themselves (see iiwa14.xml).

The IK works on q_ref, the commanded configuration, not on the measured one, as a joint-position
interface of a real arm does; the measured state only bounds q_ref (step 3).  The clearance
filter checks what is commanded: the last q_ref of each tick.

A target whose wrist centre lies outside the shoulder-to-wrist distances the arm can realise
(:func:`sct_sim.robot.reach_limits`) is refused, and the previous one kept, or, with
``ControllerParams.beyond_reach`` 'nearest', moved along the line from the shoulder to the
nearest pose inside that shell, its orientation kept; a target inside the shell but beyond the
joint limits is approached as far as the limits allow.  NaN, infinite or non-orthonormal
targets raise ValueError.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from sct_sim import robot as robot_mod
from sct_sim.safety_filter import ClearanceFilter, ClearanceReport


BEYOND_REACH = ('hold', 'nearest')
"""The values of ControllerParams.beyond_reach."""


@dataclass
class ControllerParams:
    """Parameters of the Cartesian position controller."""

    control_rate: float = 100.0
    """Controller ticks per second (Hz)."""
    ik_iterations: int = 1
    """Damped least-squares iterations per tick (the reference moves a few millimetres per
    tick, so one iteration is close to converged and the rest is corrected the next tick)."""
    ik_damping: float = 0.01
    """Damping lambda of the least-squares solve, (J J^T + lambda^2 I)^-1 (m or rad)."""
    nullspace_gain: float = 1.0
    """Rate (1/s) at which the redundant degree of freedom is pulled towards `posture`."""
    posture: tuple = tuple(robot_mod.READY)
    """Preferred joint configuration for the null-space task (rad, 7 values)."""
    max_linear_speed: float = 0.5
    """Largest speed of the reference tool position (m/s)."""
    max_angular_speed: float = 2.0
    """Largest angular speed of the reference tool orientation (rad/s)."""
    velocity_scale: float = 0.8
    """Fraction of the joint velocity limits the commanded joint motion may use.  The servos
    overshoot an abrupt start by up to about 15 %, so 0.8 keeps the measured joint speeds
    inside the limits."""
    joint_margin: float = 0.02
    """Distance kept from the joint position limits (rad)."""
    max_servo_error: float = 0.25
    """Largest difference between the commanded and the measured joint position (rad)."""
    reach_margin: float = 0.01
    """Margin inside the arm's reach shell for accepting a target (m)."""
    beyond_reach: str = 'hold'
    """What a target outside the reach shell does: 'hold' refuses it (the arm keeps the
    previous target); 'nearest' goes to the nearest pose inside the shell instead (the same
    orientation, the wrist moved along the line from the shoulder), so that a motion pushing
    past the edge of the workspace slides along it rather than stopping."""

    def __post_init__(self):
        if not self.control_rate > 0:
            raise ValueError(f'control_rate must be > 0, got {self.control_rate}')
        if int(self.ik_iterations) < 1:
            raise ValueError(f'ik_iterations must be >= 1, got {self.ik_iterations}')
        if not self.ik_damping >= 0:
            raise ValueError(f'ik_damping must be >= 0, got {self.ik_damping}')
        if not 0 < self.velocity_scale <= 1:
            raise ValueError(f'velocity_scale must be in (0, 1], got {self.velocity_scale}')
        if len(self.posture) != 7:
            raise ValueError(f'posture must have 7 values, got {len(self.posture)}')
        for name in ('max_linear_speed', 'max_angular_speed', 'max_servo_error'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)}')
        if self.beyond_reach not in BEYOND_REACH:
            raise ValueError(f'beyond_reach must be one of {", ".join(BEYOND_REACH)}, '
                             f'got {self.beyond_reach!r}')


@dataclass
class TargetCheck:
    """Whether a target was accepted, and why not; an accepted target moved into the arm's
    reach says so in `reason` too."""

    accepted: bool
    reason: str = ''


def validate_pose(pose: pin.SE3, what: str = 'target') -> None:
    """Raise ValueError when `pose` has non-finite entries or a non-orthonormal rotation."""
    if not isinstance(pose, pin.SE3):
        raise ValueError(f'{what} must be a pinocchio SE3, got {type(pose).__name__}')
    rotation, translation = pose.rotation, pose.translation
    if not (np.all(np.isfinite(rotation)) and np.all(np.isfinite(translation))):
        raise ValueError(f'{what} has non-finite entries: translation {translation.tolist()}')
    if np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-6 or np.linalg.det(rotation) < 0:
        raise ValueError(f'{what} rotation is not a rotation matrix: {rotation.tolist()}')


class _Interpolation:
    """The reference's way to the target: equal increments over a number of ticks, the
    translation along a straight line, the rotation along the geodesic (body frame)."""

    __slots__ = ('dp', 'n_lin', 'dR', 'n_ang')

    def __init__(self, dp=None, n_lin=0, dR=None, n_ang=0):
        self.dp, self.n_lin, self.dR, self.n_ang = dp, n_lin, dR, n_ang


class CartesianController:
    """Tool-pose controller for the 7 arm joints (see the module docstring).

    kinematics: pinocchio model with the tool frame (:func:`sct_sim.robot.build_pinocchio_model`).
    kp, kv: servo gains per joint (for the velocity lead). ctrl_range: (7, 2) set-point limits.
    clearance: a clearance filter on the same model, or None for none.
    """

    def __init__(self, kinematics: pin.Model, kp, kv, ctrl_range, params: ControllerParams | None = None,
                 tool_frame: str = robot_mod.TOOL_FRAME, clearance: ClearanceFilter | None = None):
        self.params = params or ControllerParams()
        if clearance is not None and clearance.model is not kinematics:
            raise ValueError('the clearance filter must be built on the controller\'s '
                             'kinematic model')
        self.clearance = clearance
        self.clearance_report = ClearanceReport()
        """What the clearance filter did in the last tick."""
        self.model = kinematics
        self.data = kinematics.createData()
        if not kinematics.existFrame(tool_frame):
            raise ValueError(f'kinematic model has no frame {tool_frame!r}')
        self.frame_id = kinematics.getFrameId(tool_frame)
        self.tool_in_link7 = kinematics.frames[self.frame_id].placement.copy()
        p = self.params
        self.dt = 1.0 / p.control_rate
        self.lower = kinematics.lowerPositionLimit + p.joint_margin
        self.upper = kinematics.upperPositionLimit - p.joint_margin
        self.max_joint_step = p.velocity_scale * np.asarray(kinematics.velocityLimit) * self.dt
        if not np.all(np.isfinite(self.max_joint_step)):
            raise ValueError('kinematic model needs finite velocity limits')
        self.lead = np.asarray(kv, float) / np.asarray(kp, float)
        self.ctrl_range = np.asarray(ctrl_range, float)
        self._ctrl_lo = self.ctrl_range[:, 0].copy()
        self._ctrl_hi = self.ctrl_range[:, 1].copy()
        self._inv_max_joint_step = 1.0 / self.max_joint_step
        self.posture = np.asarray(p.posture, float)
        self.reach = robot_mod.reach_limits(p.reach_margin)
        self._damping = p.ik_damping ** 2 * np.eye(6)
        self.q_ref = np.zeros(7)
        self.dq_ref = np.zeros(7)
        self.reference = pin.SE3.Identity()
        self.target = pin.SE3.Identity()
        self._interp = _Interpolation()
        self.saturated = False
        """True when the last tick's joint step was scaled down to the velocity limits."""

    # ------------------------------------------------------------------ kinematics helpers
    def forward(self, q) -> pin.SE3:
        """Tool pose for joint positions q (base frame)."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, float))
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).copy()

    def _dls_step(self, q, goal: pin.SE3, nullspace: bool, locked=None):
        """One damped least-squares step from q towards goal; joints in `locked` (a boolean
        mask) are left out (their Jacobian columns zeroed) and do not move."""
        # computeJointJacobians also runs the forward kinematics that the frame placement needs.
        model, data, fid = self.model, self.data, self.frame_id
        pin.computeJointJacobians(model, data, q)
        i_m_d = pin.updateFramePlacement(model, data, fid).actInv(goal)
        err = pin.log6(i_m_d).vector
        J = -pin.Jlog6(i_m_d.inverse()) @ pin.getFrameJacobian(model, data, fid,
                                                              pin.ReferenceFrame.LOCAL)
        if locked is not None:
            J[:, locked] = 0.0
        # Damped pseudo-inverse J^T (J J^T + lambda^2 I)^-1 (6 x 6 inverse: cheapest in numpy).
        pinv = J.T @ np.linalg.inv(J @ J.T + self._damping)
        dq = pinv @ err
        np.negative(dq, out=dq)
        if nullspace:
            z = (self.params.nullspace_gain * self.dt) * (self.posture - q)
            if locked is not None:
                z[locked] = 0.0
            dq += z - pinv @ (J @ z)
        return dq, err

    def solve(self, goal: pin.SE3, q_seed, iterations: int = 500, tol: float = 1e-10,
              step: float = 0.5, max_step: float = 0.2):
        """Full IK solve from q_seed (joint limits kept, null space towards the posture).

        Each iteration moves `step` times the damped least-squares step, at most `max_step` rad
        per joint.  Returns (q, error_norm), error_norm being the norm of the log6 error.
        """
        validate_pose(goal, 'IK goal')
        q = np.clip(np.asarray(q_seed, float).copy(), self.lower, self.upper)
        err_norm = np.inf
        iterations = int(iterations)
        for i in range(iterations):
            # The damped pseudo-inverse makes the null-space pull leak a little into the task,
            # so the last part of the solve (or once close) runs without it.
            nullspace = i < iterations // 2 and err_norm > 1e-4
            dq, err = self._dls_step(q, goal, nullspace=nullspace)
            err_norm = float(np.linalg.norm(err))
            if err_norm < tol:
                break
            dq *= step
            largest = np.max(np.abs(dq))
            if largest > max_step:
                dq *= max_step / largest
            q = np.clip(q + dq, self.lower, self.upper)
        return q, err_norm

    def reachable(self, target: pin.SE3) -> TargetCheck:
        """Whether the target's wrist centre lies inside the arm's reach shell."""
        distance = robot_mod.wrist_distance(target * self.tool_in_link7.inverse())
        lo, hi = self.reach
        if distance > hi:
            return TargetCheck(False, f'target out of reach: wrist {distance:.3f} m from the '
                                      f'shoulder, at most {hi:.3f} m')
        if distance < lo:
            return TargetCheck(False, f'target too close to the shoulder: wrist {distance:.3f} m '
                                      f'from it, at least {lo:.3f} m')
        return TargetCheck(True)

    def nearest_reachable(self, target: pin.SE3) -> pin.SE3:
        """The target with its wrist centre moved along the line from the shoulder into the
        reach shell (unchanged when it is inside); the orientation is kept."""
        offset = robot_mod.wrist_offset(target * self.tool_in_link7.inverse())
        distance = float(np.linalg.norm(offset))
        lo, hi = self.reach
        # A micrometre inside the shell, so that the moved target passes reachable().
        inside = min(max(distance, lo + 1e-6), hi - 1e-6)
        if inside == distance:
            return target.copy()
        direction = offset / distance if distance > 0 else np.array([0.0, 0.0, 1.0])
        return pin.SE3(target.rotation, target.translation + (inside - distance) * direction)

    # ------------------------------------------------------------------ control
    def reset(self, q) -> None:
        """Hold the configuration q: reference, target and q_ref all at q."""
        q = np.asarray(q, float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f'joint positions must be 7 finite values, got {q!r}')
        self.q_ref = q.copy()
        self.dq_ref = np.zeros(7)
        self.reference = self.forward(q)
        self.target = self.reference.copy()
        self._interp = _Interpolation()
        self.saturated = False
        if self.clearance is not None:
            self.clearance.reset(self.q_ref)
        self.clearance_report = ClearanceReport()

    def set_target(self, target: pin.SE3, duration: float | None = None) -> TargetCheck:
        """Command a tool pose; with a duration (s) the reference arrives after that long."""
        validate_pose(target)
        check = self.reachable(target)
        if not check.accepted:
            if self.params.beyond_reach == 'hold':
                return check
            target = self.nearest_reachable(target)
            check = TargetCheck(True, f'{check.reason}: moved to the nearest reachable pose')
        self.target = target.copy()
        p = self.params
        ref = self.reference
        delta = target.translation - ref.translation
        rot = pin.log3(ref.rotation.T @ target.rotation)
        dist = math.sqrt(delta @ delta)
        angle = math.sqrt(rot @ rot)
        # Ticks each part needs at the speed limits; with a duration, at least that many.
        n_lin = math.ceil(dist / (p.max_linear_speed * self.dt) - 1e-9)
        n_ang = math.ceil(angle / (p.max_angular_speed * self.dt) - 1e-9)
        if duration is not None:
            if not duration > 0:
                raise ValueError(f'duration must be > 0, got {duration}')
            ticks = max(1, int(round(duration / self.dt)))
            n_lin, n_ang = max(n_lin, ticks), max(n_ang, ticks)
        # One count for both: the reference moves along one path from the start to the target.
        n_lin = n_ang = max(n_lin, n_ang, 1)
        self._interp = _Interpolation(delta / n_lin, n_lin, pin.exp3(rot / n_ang), n_ang)
        return check

    def _advance_reference(self) -> None:
        it = self._interp
        if it.n_lin == 0 and it.n_ang == 0:
            return
        ref = self.reference
        if it.n_lin:
            it.n_lin -= 1
            position = self.target.translation if it.n_lin == 0 else ref.translation + it.dp
        else:
            position = ref.translation
        if it.n_ang:
            it.n_ang -= 1
            rotation = self.target.rotation if it.n_ang == 0 else ref.rotation @ it.dR
        else:
            rotation = ref.rotation
        self.reference = pin.SE3(rotation, position)

    def tick(self, q_measured) -> np.ndarray:
        """One control tick: returns the 7 servo set-points for the next 1 / control_rate s."""
        self._advance_reference()
        q = self.q_ref.copy()
        n = int(self.params.ik_iterations)
        for i in range(n):
            dq, _ = self._dls_step(q, self.reference, nullspace=(i == n - 1))
            q += dq
        # Joints that the step would push past a limit are locked at the limit and the step is
        # solved again without them, so the other joints take over what they can.
        outside = (q < self.lower) | (q > self.upper)
        if outside.any():
            locked_at = np.clip(q[outside], self.lower[outside], self.upper[outside])
            q = self.q_ref.copy()
            q[outside] = locked_at
            dq, _ = self._dls_step(q, self.reference, nullspace=True, locked=outside)
            q += dq
        step = q - self.q_ref
        ratio = (np.abs(step) * self._inv_max_joint_step).max()
        self.saturated = ratio > 1.0
        if self.saturated:
            step /= ratio
        q_new = self.q_ref + step
        np.minimum(q_new, self.upper, out=q_new)
        np.maximum(q_new, self.lower, out=q_new)
        limit = self.params.max_servo_error
        np.minimum(q_new, q_measured + limit, out=q_new)
        np.maximum(q_new, q_measured - limit, out=q_new)
        if self.clearance is not None:
            q_new = self.clearance.filter(self.q_ref, q_new)
            self.clearance_report = self.clearance.report
        self.dq_ref = (q_new - self.q_ref) * self.params.control_rate
        self.q_ref = q_new
        ctrl = q_new + self.lead * self.dq_ref
        np.minimum(ctrl, self._ctrl_hi, out=ctrl)
        np.maximum(ctrl, self._ctrl_lo, out=ctrl)
        return ctrl
