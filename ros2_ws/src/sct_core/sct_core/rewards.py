"""Reward functions of the four experimental conditions (paper Section IV-B and VI-B).

=============  ==============================================================================
condition      reward of one step (terms, summed)
=============  ==============================================================================
sct-shaped     ``k (d_{t-1} - d_t) - a^T R a`` + terminal (Eq. 5; Eq. 10-11 with k = 20, R = I,
               terminal +20 success, -20 collision; -20 spill, see below)
sct-sparse     ``- a^T R a`` + terminal (Eq. 10-11 without the shaping term, R = 0.01 I,
               -20 spill; R see below)
shaped         Eq. 6-9: ``15 (j_{t-1} - j_t)`` (+0.2 when j_t <= 0.065 m, the paper's 0.04
               m does not fit this scene: see below) + r_tilt / 4 with Euler-angle changes
               of the thermos tip in the mug tip frame; terminal +200 success, -20
               collision (Table I's collision penalty, see below); on request a tilt
               phase (Table I, see below)
sparse         terminal only (+20 success, -20 collision, -20 spill: the paper says RL-Sparse
               uses the same function as RL-SCT-Sparse; the action cost is left out as
               DESIGN.md asks)
=============  ==============================================================================

The spill penalty is a deviation from Eq. 11, which names only success and collision.  Table I
lists a penalty for spilling in the RL reward; with the SCT the template keeps pours inside the
envelope where the balls land in the mug, but the second ball can still come down on the
first, and without a penalty a spilled pour costs nothing the policy can tell from a timeout.
The SCT conditions and RL-Sparse (the same function) give -20 for a spill; RL-Shaped keeps
Eq. 9.  ``make_reward(condition, {'spill': 0.0})`` gives the paper's Eq. 11; bench/README.md
measures both.

The action cost of sct-sparse
-----------------------------
Eq. 10 has R = I for actions in the paper's units, which the paper does not give.  Here an
action is the template input in [-1, 1] per axis (2.5 cm per step at 1), and a pour takes
some 50-100 steps.  With R = I and the paper's discount 0.95, standing still (return 0) beats
even the fastest successful pour in discounted return: about 25 steps of motion cost
-sum 0.95^t |a|^2, roughly -7 to -15, against +20 * 0.95^T, under 2 for T >= 50.  So a correct
learner stops moving before it ever sees a success (measured: every episode a timeout, the
mean |a| falling towards 0, on every seed tried).  sct-sparse therefore uses R = 0.01 I
(`SPARSE_ACTION_WEIGHTS`): the action cost of a whole 150-step episode at full input stays
below 4.5, under the terminal reward, and still prefers smooth, short motions.  sct-shaped
keeps R = I: its progress term pays for motion towards the goal.  `make_reward('sct-sparse',
{'action_weights': [1, 1, 1]})` gives Eq. 10's R = I.

RL-Shaped's pouring branch
--------------------------
Eq. 7-8 switch to their pouring branch (+0.2 per step, and 20 times the change of the pouring
angle instead of minus its size) when the tip-to-tip distance j is at most 0.04 m.  In this
scene no pour is possible there: the tip of the thermos tilted towards the mug cannot come
within 4 cm of the mug tip (the centre of its rim) without its body touching the mug, and
successful pours leave from j = 5-6 cm (scripted pours through the baselines' twist,
``bench/baseline_pours.py``: every one at j <= 0.04 m touched the mug, pours at j = 0.057 m
succeeded; the balls of the learned SCT pours left at j = 52-62 mm).  With 0.04 m the reward
pays for tilting only where a tilted thermos collides and charges for it wherever a pour can
succeed, and RL-Shaped learned to drive into the mug (seed 0: 1,118 collisions and no success
in 1,250 episodes, bench/results/fig5-shaped-near-4cm).  The threshold is therefore 0.065 m
here, the farthest of those exits rounded up; ``make_reward('shaped', {'near_distance':
0.04})`` gives the paper's value.

RL-Shaped's tilt phase
----------------------
Table I divides RL-Shaped's reward into three phases like the template's states, and its Tilt
phase gives "reward for moving and tilting towards the target simultaneously"; Eq. 7-8 have
two branches, and the far one charges for every angle change.  In this scene the pouring
branch cannot be reached upright: the upright thermos (15 cm long, 3.8 cm in radius, its tip
the centre of the opening) cannot bring its tip within about 10 cm of the mug tip, since
beside the mug (9.5 cm tall) its bottom reaches the table and over the mug the rim; only a
tilted thermos gets closer (``bench/baseline_pours.py`` tilts 75 degrees 17 cm over the mug
before it comes down, and the balls leave at about 100 degrees).  So Eq. 8 as printed charges
all of the approach tilt and pays only for the last 25-40 degrees of a pour, after a 6-D
motion that exploration has to find unpaid.  ``make_reward('shaped', {'tilt_distance':
0.2})`` adds a tilt phase: between near_distance and tilt_distance (0.20 m, where the
template's Tilt state starts) the change of the pouring angle is paid as in the pouring branch
(20 times, towards the mug) while the angle is under tilt_cap_deg (60 degrees, the template's
approach tilt), and charged as in the far branch above it; the other two angles are charged as
everywhere.  It stays an option, off by default: it did not make RL-Shaped learn (seeds 0
and 1, 1,250 episodes each: one success; with a spill penalty of -20 as well, none;
bench/README.md, "Fig. 5").

RL-Shaped's mug tip over the rim
--------------------------------
Eq. 7's j is the distance from the thermos tip to the mug tip.  Around the rim centre the
pouring branch's 4 cm cannot be reached (above), and the distance term pulls the tip towards
a point that the tilted thermos reaches only through the rim.  ``make_reward('shaped',
{'target_offset': [0, 0, 0.055], 'near_distance': 0.04})`` measures j to the point 5.5 cm
over the rim centre instead (the pouring template's pour_ceiling, the highest point its pours
leave from), with the paper's 0.04 m around it: the ball of the pouring branch then holds the
spots where pours succeed (scripted twist pours from 5 cm over the rim on the axis and 2.7 cm
beside it) and none that is inside the mug.  An option, off by default (bench/README.md,
"Fig. 5").

RL-Shaped's collision penalty
-----------------------------
Table I lists a penalty for collision in every phase of the RL reward function, but Eq. 9 as
printed gives 0 for every ending but success.  With 0, a straight drive into the mug is paid by
the distance term (some +4 over its 15-30 steps) and ends the episode at no cost, while the
+0.2 per step of hovering near the mug is worth at most 4 at the discount 0.95: RL-Shaped
learned to drive into the mug and stayed there (bench/README.md, "Fig. 5").  RL-Shaped
therefore gets Eq. 11's -20 for a collision, the paper's own collision penalty;
``make_reward('shaped', {'collision': 0.0})`` gives Eq. 9 as printed.  Spills keep Eq. 9's 0:
Table I says RL-Shaped penalises spilling by penalising rotation (Eq. 8).

The distance term at a state change
-----------------------------------
``d`` is the transition distance of the SCT state, and the distance function changes meaning
when the FSM changes state (Tilt measures metres to the mug, Pour radians of tilt).  With the
default ``on_state_change='remeasure'`` the term of a step is computed with the function of
the state the step *ended* in, applied to both poses::

    term_t = k * (f_{q_t}(s_{t-1}) - f_{q_t}(s_t))

so a state change never produces a jump between two unrelated functions (e.g. 0.05 m minus
2.36 rad), and within a state the terms telescope as usual.  With ``on_state_change='zero'``
the term is 0 on the step where the state changes.  A state without a distance gives 0.

All rewards are pure functions of their inputs; the classes only hold parameters.
"""
import dataclasses
import enum
import math

import numpy as np

from .geometry import distance3, parse_axis, rpy_in_frame, wrap_angle

CONDITIONS = ('sct-shaped', 'sct-sparse', 'shaped', 'sparse')
#: Diagonal of R in sct-sparse's action cost (see "The action cost of sct-sparse").
SPARSE_ACTION_WEIGHTS = (0.01, 0.01, 0.01)


def normalize_condition(condition):
    """The canonical condition name ('sct_shaped' is accepted for 'sct-shaped')."""
    name = str(condition).strip().lower().replace('_', '-')
    if name not in CONDITIONS:
        raise ValueError(f'condition must be one of {", ".join(CONDITIONS)}, got {condition!r}')
    return name


def uses_sct(condition) -> bool:
    """True for the conditions that act through an SCT (sct-shaped, sct-sparse), False for the
    baselines (shaped, sparse)."""
    return normalize_condition(condition).startswith('sct-')


class Outcome(enum.IntEnum):
    """How an episode ended; the values equal sct_msgs/EpisodeOutcome.OUTCOME_*."""

    NONE = 0
    SUCCESS = 1
    SPILL = 2
    COLLISION = 3
    TIMEOUT = 4
    FAILURE = 5
    ABORTED = 6


#: Outcomes that end an episode by a terminal event (Gymnasium `terminated`).
TERMINAL = frozenset({Outcome.SUCCESS, Outcome.SPILL, Outcome.COLLISION, Outcome.FAILURE,
                      Outcome.ABORTED})
#: Outcomes that cut an episode short without a terminal event (Gymnasium `truncated`).
TRUNCATING = frozenset({Outcome.TIMEOUT})


@dataclasses.dataclass(frozen=True)
class Events:
    """Event flags measured by the robot (RobotState) after a step."""

    success: bool = False
    """Both balls are in the mug."""
    collision: bool = False
    """The arm or the thermos touched the table or the mug."""
    spill: bool = False
    """A ball left the thermos and did not land in the mug."""
    timeout: bool = False
    """The robot's step limit was reached."""

    def outcome(self):
        """One outcome; a collision outranks a spill, which outranks success and timeout."""
        if self.collision:
            return Outcome.COLLISION
        if self.spill:
            return Outcome.SPILL
        if self.success:
            return Outcome.SUCCESS
        if self.timeout:
            return Outcome.TIMEOUT
        return Outcome.NONE


NO_EVENTS = Events()


# --------------------------------------------------------------------------- pure functions

def action_cost(action, weights=None):
    """a^T R a for a diagonal R given by `weights` (identity when None)."""
    if weights is None:
        return sum(a * a for a in action)
    if len(weights) != len(action):
        raise ValueError(f'action_weights has {len(weights)} entries for a {len(action)}-D action')
    return sum(w * a * a for w, a in zip(weights, action))


def sct_progress(d_prev, d_now, k):
    """k (d_{t-1} - d_t), the shaping term of Eq. 5 / Eq. 10."""
    return k * (d_prev - d_now)


def sct_step_reward(d_prev, d_now, action, k=20.0, weights=None):
    """Eq. 5: r_t = k (d_{t-1} - d_t) - a^T R a (Eq. 10 with k = 20, R = I)."""
    return sct_progress(d_prev, d_now, k) - action_cost(action, weights)


def shaped_terms(j_prev, j_now, rpy_prev, rpy_now, p=None):
    """Eq. 6-8 for one step: (r_dist, near bonus, r_tilt / 4 weighted).

    r_dist = 15 (j_{t-1} - j_t) [+ 0.2 if j_t <= near_distance];  r_tilt = -|da_x| - |da_y| - |da_z| far
    from the mug, 20 da_x - |da_y| - |da_z| near it; r = r_dist + r_tilt / 4.  da are the
    changes of roll, pitch, yaw (wrapped to (-pi, pi]).  Which Euler angle is the pouring one
    (x = roll in the paper) and its sign come from ShapedParams.pour_axis.  Between
    near_distance and tilt_distance (Table I's Tilt phase, see "RL-Shaped's tilt phase" above)
    the pouring angle's change is paid as near the mug while the angle stays under
    tilt_cap_deg, and charged as far from it beyond.
    """
    p = p or ShapedParams()
    index, sign = parse_axis(p.pour_axis)
    near = j_now <= p.near_distance
    tilting = not near and j_now <= p.tilt_distance
    dist = p.distance_gain * (j_prev - j_now)
    bonus = p.near_bonus if near else 0.0
    deltas = [wrap_angle(b - a) for a, b in zip(rpy_prev, rpy_now)]
    tilt = 0.0
    for i, d in enumerate(deltas):
        if near and i == index:
            tilt += p.tilt_gain * sign * d
        elif i == index and tilting:
            cap = math.radians(p.tilt_cap_deg)
            before = sign * rpy_prev[i]
            after = before + sign * d
            tilt += p.tilt_gain * (min(after, cap) - min(before, cap))
            tilt -= abs(max(after, cap) - max(before, cap))
        else:
            tilt -= abs(d)
    return dist, bonus, p.tilt_weight * tilt


# --------------------------------------------------------------------------- parameters

@dataclasses.dataclass
class TerminalParams:
    success: float = 20.0
    """Terminal reward on success (Eq. 11)."""
    collision: float = -20.0
    """Terminal reward on a collision (Eq. 11)."""
    spill: float = 0.0
    """Terminal reward on a spill (the paper gives none)."""
    timeout: float = 0.0
    """Terminal reward when the step limit ends the episode."""
    failure: float = 0.0
    """Terminal reward for an operator-judged failure or an aborted episode."""

    def value(self, outcome):
        if outcome == Outcome.NONE:
            return 0.0
        if outcome == Outcome.SUCCESS:
            return self.success
        if outcome == Outcome.COLLISION:
            return self.collision
        if outcome == Outcome.SPILL:
            return self.spill
        if outcome == Outcome.TIMEOUT:
            return self.timeout
        return self.failure


@dataclasses.dataclass
class SctParams(TerminalParams):
    spill: float = -20.0
    """Terminal reward on a spill: -20, as for a collision (a deviation from Eq. 11, see the
    module docstring); 0 gives the paper's reward."""
    k: float = 20.0
    """Gain k of the progress term k (d_{t-1} - d_t) (Eq. 5; 20 in Eq. 10)."""
    action_weights: tuple = ()
    """Diagonal of R in the action cost a^T R a; empty means the identity (Eq. 10)."""
    shaping: bool = True
    """Include the progress term (sct-shaped); False gives sct-sparse."""
    on_state_change: str = 'remeasure'
    """Distance term on a state change: 'remeasure' (both distances with the new state's
    function) or 'zero'."""


@dataclasses.dataclass
class ShapedParams(TerminalParams):
    success: float = 200.0
    """Terminal reward on success (Eq. 9)."""
    collision: float = -20.0
    """Terminal reward on a collision: -20, Eq. 11's value (Table I's "penalty for
    collision"; Eq. 9 as printed gives 0, see "RL-Shaped's collision penalty" above)."""
    distance_gain: float = 15.0
    """Gain of 15 (j_{t-1} - j_t) in Eq. 7."""
    near_distance: float = 0.065
    """Tip-to-tip distance (m) under which the pouring branch of Eq. 7-8 applies (the paper:
    0.04; see "RL-Shaped's pouring branch" above)."""
    near_bonus: float = 0.2
    """Constant added in the pouring branch of Eq. 7."""
    tilt_gain: float = 20.0
    """Gain of the pouring angle change in Eq. 8."""
    tilt_weight: float = 0.25
    """Weight of r_tilt in Eq. 6 (1/4)."""
    pour_axis: str = '+x'
    """Euler angle (x roll, y pitch, z yaw of the tool in the target frame) whose increase
    is rewarded while near, with its sign."""
    tilt_distance: float = 0.0
    """Tip-to-tip distance (m) under which, down to near_distance, tilting towards the mug
    is paid as in the pouring branch up to tilt_cap_deg (Table I's Tilt phase, an option; 0,
    the default, gives Eq. 8 as printed; see "RL-Shaped's tilt phase" above).  0.20 is the
    pouring template's tilt_distance."""
    tilt_cap_deg: float = 60.0
    """Pouring angle (deg) up to which tilting is paid between near_distance and
    tilt_distance (the pouring template's approach_tilt_deg; moved fast, the balls can leave
    below it)."""
    target_offset: tuple = (0.0, 0.0, 0.0)
    """Point that j is measured to, in the target frame (m): (0, 0, 0) is the mug tip itself,
    Eq. 7's j; (0, 0, h) a point h over the centre of the rim (an option, see "RL-Shaped's
    mug tip over the rim" above)."""


@dataclasses.dataclass
class SparseParams(TerminalParams):
    spill: float = -20.0
    """Terminal reward on a spill, as RL-SCT-Sparse's (the paper: the same function)."""


# --------------------------------------------------------------------------- reward objects

class Reward:
    """Base: `names` of the terms; `terms(...)` returns their values for one step."""

    condition = ''
    names = ()
    uses_distance = False

    def __init__(self, params, target_frame='mug_tip'):
        self.params = params
        self.target_frame = target_frame

    def terms(self, action, d_prev, d_now, state_changed, outcome, prev_pose, pose, scene):
        raise NotImplementedError

    def describe(self):
        return f'{self.condition}: {dataclasses.asdict(self.params)}'


class SctReward(Reward):
    """sct-shaped / sct-sparse: Eq. 5 (10) and Eq. 11."""

    uses_distance = True

    def __init__(self, params, target_frame='mug_tip'):
        super().__init__(params, target_frame)
        if params.on_state_change not in ('remeasure', 'zero'):
            raise ValueError("on_state_change must be 'remeasure' or 'zero', "
                             f'got {params.on_state_change!r}')
        self.condition = 'sct-shaped' if params.shaping else 'sct-sparse'
        self.names = (('distance', 'action_cost', 'terminal') if params.shaping
                      else ('action_cost', 'terminal'))
        self._weights = tuple(params.action_weights) or None

    def progress(self, d_prev, d_now, state_changed):
        p = self.params
        if d_prev is None or d_now is None:
            return 0.0
        if state_changed and p.on_state_change == 'zero':
            return 0.0
        return sct_progress(d_prev, d_now, p.k)

    def terms(self, action, d_prev, d_now, state_changed, outcome, prev_pose, pose, scene):
        cost = -action_cost(action, self._weights)
        terminal = self.params.value(outcome)
        if self.params.shaping:
            return (self.progress(d_prev, d_now, state_changed), cost, terminal)
        return (cost, terminal)


class ShapedReward(Reward):
    """shaped (RL-Shaped, no SCT): Eq. 6-9 from the tip-to-tip distance j and Euler angles."""

    condition = 'shaped'
    names = ('distance', 'near_bonus', 'tilt', 'terminal')

    def __init__(self, params, target_frame='mug_tip'):
        super().__init__(params, target_frame)
        parse_axis(params.pour_axis)
        offset = tuple(params.target_offset)
        if len(offset) != 3:
            raise ValueError(f'reward parameter target_offset: expected 3 values (x, y, z in '
                             f'm), got {params.target_offset!r}')
        self._offset = np.array(offset) if any(offset) else None

    def terms(self, action, d_prev, d_now, state_changed, outcome, prev_pose, pose, scene):
        frame = scene.pose(self.target_frame)
        c = (frame.act(self._offset).tolist() if self._offset is not None
             else scene.position(self.target_frame))
        j_prev = distance3(prev_pose.translation.tolist(), c)
        j_now = distance3(pose.translation.tolist(), c)
        dist, bonus, tilt = shaped_terms(j_prev, j_now, rpy_in_frame(frame, prev_pose),
                                         rpy_in_frame(frame, pose), self.params)
        return (dist, bonus, tilt, self.params.value(outcome))


class SparseReward(Reward):
    """sparse (RL-Sparse, no SCT): the terminal reward only."""

    condition = 'sparse'
    names = ('terminal',)

    def terms(self, action, d_prev, d_now, state_changed, outcome, prev_pose, pose, scene):
        return (self.params.value(outcome),)


def _apply(params, overrides, condition):
    fields = {f.name: f for f in dataclasses.fields(params)}
    for key, value in (overrides or {}).items():
        if key not in fields or key == 'shaping':
            allowed = sorted(k for k in fields if k != 'shaping')
            raise ValueError(f'reward parameter {key!r} is not one of {condition}\'s {allowed}')
        default = getattr(params, key)
        try:
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise TypeError
                v = value
            elif isinstance(default, float):
                v = float(value)
                if not math.isfinite(v):
                    raise TypeError
            elif isinstance(default, tuple):
                v = tuple(float(x) for x in value)
                signed = key == 'target_offset'
                if not all(math.isfinite(x) and (signed or x >= 0.0) for x in v):
                    raise TypeError
            else:
                if not isinstance(value, str):
                    raise TypeError
                v = value
        except (TypeError, ValueError):
            raise ValueError(f'reward parameter {key!r}: expected a value like {default!r}, '
                             f'got {value!r}') from None
        setattr(params, key, v)
    return params


def make_reward(condition, overrides=None, target_frame='mug_tip'):
    """The reward of a condition ('sct-shaped', 'sct-sparse', 'shaped', 'sparse') with its
    paper defaults, changed by `overrides` (a dict of parameter names to values)."""
    condition = normalize_condition(condition)
    if condition == 'sct-shaped':
        return SctReward(_apply(SctParams(), overrides, condition), target_frame)
    if condition == 'sct-sparse':
        return SctReward(_apply(SctParams(shaping=False, action_weights=SPARSE_ACTION_WEIGHTS),
                                overrides, condition), target_frame)
    if condition == 'shaped':
        return ShapedReward(_apply(ShapedParams(), overrides, condition), target_frame)
    return SparseReward(_apply(SparseParams(), overrides, condition), target_frame)
