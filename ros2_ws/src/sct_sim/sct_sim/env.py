"""The pouring task as a Gymnasium environment (SctGymEnv), over two interchangeable backends.

One environment step is one SCT step.  A backend runs it for an action and answers with a
Transition:

* ``InProcessBackend``: the MuJoCo pouring sim and the SCT engine library in this process,
  no DDS (experiments, tests, the reference for the graph's speed).  The SCT engine
  (sct_core) turns the action and the measured thermos-tip pose into a target (Input Mapping +
  Active Constraints), PouringSim runs the controller towards it, and the engine evaluates the
  measured pose after the step (FSM transition, reward, observation, episode end);
* ``sct_learner.graph_backend.GraphBackend``: the ROS graph (``sct_engine`` + ``sim`` or
  ``sara_bridge``), one SctAction out, one SctStatus back.

Both execute the same library code, and the in-process backend passes poses through the same
message conversion (``sct_core.msg_poses``) the nodes use, so for one seed and one action sequence
the two produce the same transitions.

- The condition ('sct-shaped', 'sct-sparse', 'shaped', 'sparse') selects the reward, through
  ``sct_core.engine.default_template_for`` the template: 'pouring' (3 inputs) for the SCT
  conditions, 'none' (6 inputs: an end-effector velocity) for the baselines, and through
  ``sct_sim.pouring.sim_params_for`` the simulation (the baselines without the arm's
  clearance filter).
- Observation: the thermos-tip pose in the mug-tip frame, [x, y, z, rotation vector] (float32).
- ``terminated``: success, spill or collision; ``truncated``: the robot's step limit
  (SimParams.max_steps in the sim), also where a spill let the episode run on to it
  (SimParams.spill_ends_episode False; the outcome is then the spill).  They are never both
  true.

    env = SctGymEnv.in_process('sct-shaped', seed=0)     # passes SB3's check_env
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

This module never imports rclpy.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, Optional, Protocol

import gymnasium as gym
import numpy as np

#: Observation bounds: positions within 3 m of the mug tip, rotation-vector components in
#: [-pi, pi] (pin.log3 returns angles up to pi).
OBS_LOW = np.array([-3.0, -3.0, -3.0, -np.pi, -np.pi, -np.pi], dtype=np.float32)
OBS_HIGH = -OBS_LOW


@dataclasses.dataclass
class Transition:
    """What one reset or step of a backend returns."""

    observation: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    outcome: str = 'none'
    """'none' while the episode runs; else success, spill, collision, timeout, failure, aborted."""
    state: str = ''
    """SCT state after the step."""
    transition_distance: float = 0.0
    reward_terms: dict = dataclasses.field(default_factory=dict)
    constraints_acted: tuple = ()
    detail: str = ''
    """The robot's description of what ended the episode (e.g. "link6 touched mug")."""
    balls: tuple = ()
    """At the end of an episode, where the backend knows it: one dict per ball, where it left
    the thermos and where it went (sct_sim.pour_trace.BallReport.as_dict())."""
    info: dict = dataclasses.field(default_factory=dict)
    """Further figures of the step that the backend knows (the in-process sim: the balls'
    places, the robot-side safety filter's action, a refused target), added to the step's
    Gymnasium info."""


class Backend(Protocol):
    n_inputs: int

    def reset(self, episode: int, seed: Optional[int]) -> Transition: ...

    def step(self, episode: int, step: int, action: np.ndarray,
             person: bool = False) -> Transition: ...

    def close(self) -> None: ...


class Person(Protocol):
    """A person who may drive instead of the policy (sct_learner.teleop): ``command`` gives
    the person's command for the step about to run, or None while the policy drives."""

    def command(self, episode: int, step: int, observation: np.ndarray,
                state: str) -> Optional[np.ndarray]: ...


class SctGymEnv(gym.Env):
    """Episodes of the SCT task as a Gymnasium environment.

    Episode ids start at ``first_episode`` and grow by one per reset; ``scene_seed(episode)``
    gives the seed of each episode's scene (without it, the seed given to reset(), if any).  When an episode ends, ``info['sct_episode']`` holds
    its summary (outcome, return, length, spill, collision, states visited, constraint counts)
    and ``on_episode_end(summary)`` is called; when it returns False the run is over, and the
    reset that SB3 makes right after every episode does not start another one on the robot
    (it returns the last observation; ``finished`` is then True).

    With a ``person`` (interventions), each step first asks the person: a command replaces
    the policy's action, is sent to the robot marked as the person's, and the step's info
    carries ``executed_action`` and ``person`` = True, so the replay buffer stores what was
    executed and who chose it; the summary counts these steps (``intervention_steps``).
    """

    metadata = {'render_modes': []}

    @classmethod
    def in_process(cls, condition: str = 'sct-shaped', **backend_options) -> 'SctGymEnv':
        """The environment over an InProcessBackend(condition, **backend_options)."""
        return cls(InProcessBackend(condition, **backend_options))

    def __init__(self, backend: Backend, first_episode: int = 1,
                 scene_seed: Optional[Callable[[int], int]] = None,
                 on_episode_end: Optional[Callable[[dict], bool]] = None,
                 person: Optional[Person] = None):
        super().__init__()
        self.person = person
        self._state = ''
        self._person_steps = 0
        self.backend = backend
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(backend.n_inputs,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self.next_episode = first_episode
        self.scene_seed = scene_seed
        self.on_episode_end = on_episode_end
        self.finished = False
        self._last_obs = np.zeros(6, dtype=np.float32)
        self.episode = None
        self._step = 0
        self._return = 0.0
        self._states = {}
        self._constraints = {}
        self._redraws = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.finished:
            return self._last_obs, {'episode_id': None, 'state': '', 'finished': True}
        self.episode = self.next_episode
        self.next_episode += 1
        # The run's scene seeds win over the seed SB3 passes to the first reset (its model
        # seed), so every episode of a run, the first included, has the scene of its id.
        scene = self.scene_seed(self.episode) if self.scene_seed else seed
        first = self.backend.reset(self.episode, scene)
        self._step, self._return = 0, 0.0
        self._states = {first.state: 0} if first.state else {}
        self._constraints = {}
        self._person_steps = 0
        # Scenes the backend drew again before this one (a start out of the arm's reach).
        self._redraws = int(first.info.get('scene_redraws', 0))
        self._state = first.state
        self._last_obs = self._obs(first)
        return self._last_obs, {'episode_id': self.episode, 'state': first.state}

    def step(self, action):
        if self.episode is None:
            raise RuntimeError('step() before reset()')
        command = None if self.person is None else self.person.command(
            self.episode, self._step, self._last_obs, self._state)
        by_person = command is not None
        if by_person:
            action = np.clip(np.asarray(command, dtype=np.float64).ravel(), -1.0, 1.0)
            self._person_steps += 1
        # A backend that never drives for a person may leave the keyword out.
        t = self.backend.step(self.episode, self._step, np.asarray(action, dtype=np.float64),
                              **({'person': True} if by_person else {}))
        self._state = t.state
        self._step += 1
        self._return += t.reward
        self._states[t.state] = self._states.get(t.state, 0) + 1
        for name in t.constraints_acted:
            self._constraints[name] = self._constraints.get(name, 0) + 1
        info = {'episode_id': self.episode, 'state': t.state, 'outcome': t.outcome,
                'reward_terms': dict(t.reward_terms), 'distance': t.transition_distance,
                'constraints_acted': t.constraints_acted, 'detail': t.detail,
                'person': by_person, **t.info}
        if by_person:
            info['executed_action'] = np.asarray(action, dtype=np.float32)
        obs = self._obs(t)
        if t.terminated or t.truncated:
            summary = {
                'episode': self.episode, 'outcome': t.outcome if t.outcome != 'none' else 'aborted',
                'return': self._return, 'length': self._step,
                # A spill also where a collision ended the episode after it (a sim that lets
                # a spilled episode run on, or both in one tick): the episode did both.
                'spill': t.outcome == 'spill' or bool(t.info.get('robot_spill')),
                'collision': t.outcome == 'collision',
                'steps_in_state': dict(self._states), 'constraint_counts': dict(self._constraints),
                'intervention_steps': self._person_steps}
            if t.detail:
                summary['detail'] = t.detail
            if t.balls:
                summary['balls'] = list(t.balls)
            if self._redraws:
                summary['scene_redraws'] = self._redraws
            info['sct_episode'] = summary
            # The episode's last transition, for a hook that must store it before the learner
            # does (sct_learner.training); not part of the summary kept in info.
            transition = (self._last_obs, np.asarray(action, dtype=np.float32), float(t.reward),
                          obs, bool(t.terminated), bool(t.truncated), by_person)
            if self.on_episode_end is not None and not self.on_episode_end(
                    dict(summary, transition=transition)):
                self.finished = True
        self._last_obs = obs
        return obs, float(t.reward), bool(t.terminated), bool(t.truncated), info

    @staticmethod
    def _obs(t: Transition) -> np.ndarray:
        return np.clip(np.asarray(t.observation, dtype=np.float32), OBS_LOW, OBS_HIGH)

    def close(self):
        self.backend.close()


def transition_from_evaluation(ev, reward: Optional[float] = None) -> Transition:
    """Transition from an sct_core Evaluation (reward 0 for the start of an episode)."""
    return Transition(observation=np.asarray(ev.observation, dtype=np.float32),
                      reward=float(ev.reward if reward is None else reward),
                      terminated=bool(ev.terminated), truncated=bool(ev.truncated),
                      outcome=ev.outcome, state=ev.state,
                      transition_distance=float(ev.transition_distance),
                      reward_terms=dict(ev.reward_terms))


MUG_RADIUS_PARAMETERS = ('mug_radius', 'tip_keepout_radius')
"""The pouring template's radii around the mug axis that keep the thermos off the mug: each
must reach past the mug's wall, or the template steers the thermos into it."""


def check_template_clears_mug(parameters, mug_outer_radius):
    """Refuse a template whose radii around the mug (MUG_RADIUS_PARAMETERS, where it has them)
    do not reach past the simulated mug's outer radius: a mug widened with
    SimParams.mug_scale and the pouring template left at the 70 mm mug's numbers (ValueError
    naming the parameter, its value and the mug's radius)."""
    for name in MUG_RADIUS_PARAMETERS:
        value = parameters.get(name)
        if value is not None and not float(value) > mug_outer_radius:
            raise ValueError(
                f'template parameter {name}={value} m does not reach past the simulated '
                f'mug\'s wall (outer radius {mug_outer_radius:.4f} m): the template would steer '
                f'the thermos into the mug; give {name} for this mug (the pouring template\'s '
                f'{name} is the outer radius plus its margin, e.g. --template-param '
                f'{name}=...)')


class InProcessBackend:
    """The pouring sim and the SCT engine in this process (no ROS).

    template: template name or path (default: the condition's); template_parameters and
    reward_overrides: mappings that override the template's parameters and the reward's
    (as the engine node's ``template_overrides`` / ``reward_overrides``); sim_params: a
    ``sct_sim.pouring.SimParams``, or a mapping of the fields that differ from the condition's
    simulation (``sct_sim.pouring.sim_params_for``: the baselines without the arm's clearance
    filter); seed: seed of the scene
    generator for resets without a seed of their own; action_scale: the engine's.
    """

    def __init__(self, condition: str = 'sct-shaped', template: Optional[str] = None,
                 sim_params=None, template_parameters: Optional[dict] = None,
                 reward_overrides: Optional[dict] = None, seed: Optional[int] = None,
                 action_scale: Optional[float] = None):
        from sct_core.engine import SctEngine, default_template_for
        from sct_core.msg_poses import message_roundtrip
        from sct_core.rewards import make_reward
        from sct_core.loader import load_template
        from sct_sim.pouring import PouringSim, sim_params_for

        tpl = load_template(template or default_template_for(condition), template_parameters)
        self.engine = SctEngine(tpl, make_reward(condition, reward_overrides, tpl.target_frame),
                                action_scale)
        if sim_params is None or isinstance(sim_params, dict):
            sim_params = sim_params_for(condition, **(sim_params or {}))
        self.sim = PouringSim(sim_params, np.random.default_rng(seed))
        check_template_clears_mug(tpl.parameters, self.sim.obstacles.mug_radius)
        self.n_inputs = self.engine.n_inputs
        self._roundtrip = message_roundtrip
        self._obs = None

    def _measured(self, sim_obs):
        """Tool pose and scene as the engine node sees them after the message conversion."""
        rt = self._roundtrip
        return rt(sim_obs.tool_pose), {k: rt(v) for k, v in sim_obs.scene.items()}

    def measured(self):
        """(tool pose, scene frames) of the latest measurement, as the engine used them."""
        return self._measured(self._obs)

    def reset(self, episode, seed):
        self._obs = self.sim.reset(seed=seed)
        tool, scene = self._measured(self._obs)
        first = transition_from_evaluation(self.engine.reset(tool, scene), reward=0.0)
        if self.sim.scene_redraws:
            first.info['scene_redraws'] = self.sim.scene_redraws
        return first

    def step(self, episode, step, action, person=False):
        tool, scene = self._measured(self._obs)
        plan = self.engine.plan(action, tool, scene)
        self._obs = self.sim.step(self._roundtrip(plan.target))
        tool, scene = self._measured(self._obs)
        evaluation = self.engine.evaluate(tool, scene, self._obs.events)
        t = transition_from_evaluation(evaluation)
        t.constraints_acted = tuple(plan.constraints_acted)
        obs = self._obs
        t.info = {'previous_state': evaluation.previous_state, 'step': obs.step,
                  'ball_places': obs.ball_places,
                  'target_rejected': obs.target_rejected, 'action_clamped': bool(plan.clamped),
                  'robot_spill': bool(obs.events.spill),
                  'clearance_action': obs.clearance.action,
                  'clearance_detail': obs.clearance.describe()}
        t.detail = obs.detail
        if t.terminated or t.truncated:
            t.balls = tuple(b.as_dict() for b in self._obs.balls_report)
        return t

    def close(self):
        pass
