"""The SCT engine: runs a template's FSM over the steps of an episode (ROS-free).

One RL step has two halves, because the robot executes the target between them:

1. :meth:`SctEngine.plan` (action, tool pose, scene) -> :class:`Plan`: the current state's
   Input Mapping (Eq. 1-2) and Active Constraints (Eq. 3) turn the measured tool pose and the
   action into the target pose, with what every constraint did.
2. :meth:`SctEngine.evaluate` (tool pose after the step, scene, events) -> :class:`Evaluation`:
   the transition distances (Eq. 4) of the measured pose, the FSM transition (at most one per
   step), the reward terms, the observation and the episode's end.

:meth:`SctEngine.step` does both, taking the target as the pose after the step unless told
otherwise (a kinematic robot), so one call maps (current pose, action, scene) to the target,
the constraint effects, the distances, the new state and the reward terms.

Transitions are decided on the *measured* pose after the step, so the FSM follows where the
robot is, not where it was sent.  The state a step starts in decides its mapping and
constraints; a transition takes effect from the next step.  The initial state after
:meth:`SctEngine.reset` is the template's ``initial_state`` (no transition is taken at reset).
"""
import dataclasses
import math

import numpy as np
import pinocchio as pin

from .geometry import Scene, observation
from .template import ConstraintEffect
from .rewards import NO_EVENTS, TERMINAL, TRUNCATING, Events, Outcome, make_reward, uses_sct

__all__ = ['CLAMPED', 'Evaluation', 'Events', 'OK', 'Plan', 'REJECTED', 'SctEngine',
           'StepResult', 'default_template_for', 'sanitize_action']

OK, CLAMPED, REJECTED = 'ok', 'clamped', 'rejected'


def sanitize_action(raw, n):
    """Validate a policy action for a template with n inputs.

    Returns ``(action, verdict, reason)``: ``verdict`` is 'ok', 'clamped' (finite values outside
    [-1, 1] were clipped to it) or 'rejected' (wrong length, not numbers, NaN or inf): a
    rejected action is replaced by the zero action, which holds the pose (projected on the
    state's constraints), so the step is still answered and still safe.
    """
    zero = (0.0,) * n
    try:
        vals = [float(x) for x in raw]
    except (TypeError, ValueError):
        return zero, REJECTED, 'not a sequence of numbers'
    if len(vals) != n:
        return zero, REJECTED, f'{len(vals)} values, the template takes {n}'
    clamped = False
    for i, v in enumerate(vals):
        if not math.isfinite(v):
            return zero, REJECTED, f'value {i} is {v}'
        if v > 1.0:
            vals[i] = 1.0
            clamped = True
        elif v < -1.0:
            vals[i] = -1.0
            clamped = True
    if clamped:
        return tuple(vals), CLAMPED, 'values outside [-1, 1] clipped'
    return tuple(vals), OK, ''


@dataclasses.dataclass(slots=True)
class Plan:
    """First half of a step: the target for the robot."""

    step: int
    state: str            # the state whose mapping and constraints made the target
    action: tuple         # the validated (clamped) action the step used
    clamped: bool         # values outside [-1, 1] were clipped
    pose: pin.SE3         # the measured tool pose the step started from
    mapped: pin.SE3       # H^im_{t+1}: after the Input Mapping (Eq. 2)
    target: pin.SE3       # H^ac_{t+1}: after the Active Constraints (Eq. 3)
    effects: tuple        # ConstraintEffect per constraint of the state, in order
    constraint_active: bool

    @property
    def constraints_acted(self):
        return tuple(e.name for e in self.effects if e.acted)


@dataclasses.dataclass(slots=True)
class Evaluation:
    """What the engine makes of a measured pose: after a reset, or after a step."""

    state: str                 # SCT state after the step (the initial state after a reset)
    previous_state: str        # state the step started in (= state after a reset)
    transition_distance: float  # distance of `state` at the measured pose (nan: none)
    reward: float              # sum of reward_terms (0 after a reset)
    reward_terms: dict         # {term name: value}
    observation: np.ndarray    # float32 (6,): tool position in the target frame, rotation vector
    terminated: bool
    truncated: bool
    outcome: str               # 'none', 'success', 'spill', 'collision', 'timeout', ...
    transitioned: bool = False
    distances: dict = dataclasses.field(default_factory=dict)
    """{target state: distance} of previous_state's transitions at the measured pose."""

    @property
    def outcome_code(self):
        """The outcome as sct_msgs/EpisodeOutcome.OUTCOME_* value."""
        return int(Outcome[self.outcome.upper()])


@dataclasses.dataclass(slots=True)
class StepResult:
    """A whole step (Engine.step): the plan and the evaluation of the pose after it."""

    plan: Plan
    evaluation: Evaluation

    def __getattr__(self, name):  # state, reward, observation, ... of the evaluation
        return getattr(self.evaluation, name)

    @property
    def target(self):
        return self.plan.target

    @property
    def effects(self):
        return self.plan.effects

    @property
    def constraint_active(self):
        return self.plan.constraint_active

    @property
    def constraints_acted(self):
        return self.plan.constraints_acted


def default_template_for(condition):
    """'pouring' for the SCT conditions, 'none' for the baselines without SCT."""
    return 'pouring' if uses_sct(condition) else 'none'


_OUTCOME_NAMES = {o: o.name.lower() for o in Outcome}


class SctEngine:
    """Runs one template for one episode at a time.

    template: a :class:`sct_core.template.Template`; condition: a reward condition name
    ('sct-shaped', 'sct-sparse', 'shaped', 'sparse') or a :class:`sct_core.rewards.Reward`;
    action_scale (default 1) multiplies the validated action before the Input Mapping (speed
    limits of the mapping still apply); max_steps > 0 truncates an episode after that many
    steps (0: the robot's timeout flag only).
    """

    observation_size = 6

    def __init__(self, template, condition='sct-shaped', action_scale=None, max_steps=0):
        reward = condition
        if isinstance(reward, str):
            reward = make_reward(reward, target_frame=template.target_frame)
        action_scale = 1.0 if action_scale is None else float(action_scale)
        if not (math.isfinite(action_scale) and action_scale > 0.0):
            raise ValueError(f'action_scale must be a number > 0, got {action_scale!r}')
        if max_steps < 0:
            raise ValueError(f'max_steps must be >= 0, got {max_steps!r}')
        self.template = template
        self.reward = reward
        self.condition = reward.condition
        self.action_scale = action_scale
        self.max_steps = int(max_steps)
        self.reward_names = tuple(reward.names)
        self._state = template.state(template.initial_state)
        self._step = 0
        self._done = True
        self._prev_pose = None
        self._plan = None
        self._cache = (None, None, None)  # (pose, state, distance) of the last evaluation

    # ---- inspection

    @property
    def n_inputs(self):
        return self.template.n_inputs

    @property
    def state(self):
        """Name of the current SCT state."""
        return self._state.name

    @property
    def current_state(self):
        """The current SctState object."""
        return self._state

    @property
    def step_index(self):
        """Steps taken in this episode (the index of the next step)."""
        return self._step

    @property
    def done(self):
        """True before the first reset and after the episode ended."""
        return self._done

    def check_scene(self, scene):
        missing = sorted(f for f in self.template.frames if f not in scene)
        if missing:
            raise ValueError(f'template {self.template.name!r} needs the scene frames {missing}; '
                             f'the scene has {sorted(scene.names())}')

    # ---- the episode

    def reset(self, tool_pose, scene, state=None):
        """Start an episode at the measured tool pose; returns the initial Evaluation.

        The episode starts in the template's initial state, or in `state` (a state name) if
        given (tests, curricula).  `scene` maps frame names to pin.SE3 (or is a Scene).
        """
        scene = _as_scene(scene)
        self.check_scene(scene)
        st_ = self.template.state(state or self.template.initial_state)
        self._state = st_
        self._step = 0
        self._done = False
        self._prev_pose = tool_pose
        self._plan = None
        d = st_.distance(tool_pose, scene) if st_.distance is not None else None
        self._cache = (tool_pose, st_, d)
        return Evaluation(st_.name, st_.name, math.nan if d is None else d, 0.0,
                          dict.fromkeys(self.reward_names, 0.0),
                          self._observation(tool_pose, scene), False, False, 'none')

    def plan(self, action, tool_pose, scene):
        """First half of a step: the target for `action` from the measured tool pose.

        The action must have n_inputs finite values (ValueError otherwise); values outside
        [-1, 1] are clipped (Plan.clamped).
        """
        if self._done:
            raise ValueError('the episode has ended (or never started): call reset() first')
        action, verdict, reason = sanitize_action(action, self.template.n_inputs)
        if verdict == REJECTED:
            raise ValueError(f'bad action for template {self.template.name!r}: {reason}')
        if not isinstance(scene, Scene):
            scene = Scene(scene)
        state = self._state
        s = self.action_scale
        a = action if s == 1.0 else tuple(s * x for x in action)
        R = tool_pose.rotation
        p = tool_pose.translation.tolist()
        mapped, R_ac, p_ac, effects = self._target(state, a, R, p, scene)
        limit = self.template.step_limit
        if limit is not None and _beyond(R, p, R_ac, p_ac, limit):
            mapped, R_ac, p_ac, effects = self._limit_step(state, a, R, p, scene, limit,
                                                           (R_ac, p_ac))
        acted = any(e.acted for e in effects)
        target = pin.SE3(R_ac, np.array(p_ac)) if acted else mapped
        plan = Plan(self._step, state.name, action, verdict == CLAMPED, tool_pose, mapped,
                    target, effects, acted)
        self._prev_pose = tool_pose
        self._plan = plan
        return plan

    @staticmethod
    def _target(state, a, R, p, scene):
        """Input Mapping (Eq. 1-2) and Active Constraints (Eq. 3) of one action."""
        dp, dR = state.input_mapping._map(a, R, p, scene)
        R_im = R if dR is None else dR @ R
        p_im = p if dp is None else (p[0] + dp[0], p[1] + dp[1], p[2] + dp[2])
        mapped = pin.SE3(R_im, np.array(p_im))
        R_ac, p_ac, effects = state.project_rp(R_im, p_im, scene)
        return mapped, R_ac, p_ac, effects

    def _limit_step(self, state, a, R, p, scene, limit, unlimited):
        """The largest scaling of the action (bisection, 1/256 resolution) whose constrained
        target stays within the template's step limit of the measured pose.  Every candidate
        is projected on the state's constraints, so the target satisfies them all; if even the
        zero action's target lies beyond the limit (the measured pose violates a constraint),
        that target is used.  Reported as the effect 'step_limit'."""
        best = self._target(state, tuple(0.0 * x for x in a), R, p, scene)
        if not _beyond(R, p, best[1], best[2], limit):
            lo, hi = 0.0, 1.0
            for _ in range(8):
                mid = 0.5 * (lo + hi)
                cand = self._target(state, tuple(mid * x for x in a), R, p, scene)
                if _beyond(R, p, cand[1], cand[2], limit):
                    hi = mid
                else:
                    lo, best = mid, cand
        mapped, R_ac, p_ac, effects = best
        R_un, p_un = unlimited
        dt = math.dist(p_un, p_ac)
        w = pin.log3(R_un.T @ R_ac)
        limited = ConstraintEffect('step_limit', 'step_limit', True, dt,
                                   math.sqrt(float(w @ w)))
        return mapped, R_ac, p_ac, tuple(effects) + (limited,)

    def evaluate(self, tool_pose, scene, events=None, outcome=None):
        """Second half of a step: `tool_pose` is measured after the robot executed the plan's
        target; `events` the robot's event flags (or `outcome`, an Outcome, directly)."""
        plan = self._plan
        if plan is None:
            raise ValueError('evaluate() needs a plan() first')
        self._plan = None
        if not isinstance(scene, Scene):
            scene = Scene(scene)
        prev_state = self._state
        new = prev_state
        R = tool_pose.rotation
        p = tool_pose.translation.tolist()
        distances = {}
        for tr in prev_state.transitions:
            d = tr.distance.value(R, p, scene)
            distances[tr.to] = d
            if new is prev_state and tr.fires(d):
                new = self.template.states[tr.to]
        changed = new is not prev_state
        dist = new.distance
        d_now = d_prev = None
        if dist is not None:
            d_now = dist.value(R, p, scene)
            if self.reward.uses_distance:
                prev = self._prev_pose
                c_pose, c_state, c_d = self._cache
                if c_pose is prev and c_state is new:
                    d_prev = c_d
                else:
                    d_prev = dist.value(prev.rotation, prev.translation.tolist(), scene)
        self._cache = (tool_pose, new, d_now)
        if outcome is None:
            outcome = (events or NO_EVENTS).outcome()
        self._step += 1
        if outcome == Outcome.NONE and self.max_steps and self._step >= self.max_steps:
            outcome = Outcome.TIMEOUT
        terms = self.reward.terms(plan.action, d_prev, d_now, changed, outcome,
                                  self._prev_pose, tool_pose, scene)
        terminated = outcome in TERMINAL
        truncated = outcome in TRUNCATING
        if outcome == Outcome.SPILL and events is not None and events.timeout:
            # A robot that lets a spilled episode run on (sct_sim's SimParams.
            # spill_ends_episode) ends it at its step limit: cut short there, not by the spill.
            terminated, truncated = False, True
        self._done = terminated or truncated
        self._state = new
        return Evaluation(new.name, prev_state.name, math.nan if d_now is None else d_now,
                          math.fsum(terms), dict(zip(self.reward_names, terms)),
                          self._observation(tool_pose, scene), terminated, truncated,
                          _OUTCOME_NAMES[outcome], changed, distances)

    def step(self, tool_pose, action, scene, events=None, next_pose=None):
        """A whole step; the pose after it is `next_pose`, or the target (kinematic robot)."""
        if not isinstance(scene, Scene):
            scene = Scene(scene)
        plan = self.plan(action, tool_pose, scene)
        return StepResult(plan, self.evaluate(plan.target if next_pose is None else next_pose,
                                              scene, events))

    def abort(self):
        """End the episode without an evaluation (e.g. the robot stopped answering)."""
        self._plan = None
        self._done = True

    def _observation(self, tool_pose, scene):
        return observation(scene.pose(self.template.target_frame), tool_pose).astype(np.float32)


def _as_scene(scene):
    return scene if isinstance(scene, Scene) else Scene(scene)


def _beyond(R, p, R2, p2, limit):
    """True when (R2, p2) is further from (R, p) than limit = (translation, rotation)."""
    dx, dy, dz = p2[0] - p[0], p2[1] - p[1], p2[2] - p[2]
    if dx * dx + dy * dy + dz * dz > limit[0] * limit[0] * (1.0 + 1e-9):
        return True
    if R2 is R:
        return False
    # rotation angle from the trace of R^T R2 (cheaper than log3)
    c = (float(np.einsum('ij,ij->', R, R2)) - 1.0) * 0.5
    return c < math.cos(limit[1]) - 1e-12
