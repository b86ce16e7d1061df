"""Demonstrations: episodes a person (or the scripted stand-in) drove, as replay-buffer transitions.

ROS-free.  A ``DemoEpisode`` holds what is needed to replay an episode through the SCT engine:
the scene frames, the measured tool pose at the reset and after every step, the 3-D (or 6-D)
command executed at every step, and the outcome.  ``demo_transitions`` replays it through an
``SctEngine`` built for the *learning run's* condition, so the rewards are those of the run's
reward function (a demo recorded under RL-SCT-Shaped gives RL-SCT-Sparse rewards to a sparse
run), with the engine's own FSM, distances and observation.  The same function serves both
paths:

* in process, ``scripted_demos`` drives episodes with the scripted stand-in for a person
  (``ScriptedPerson``: the sim's scripted pour in SCT command space) through an
  ``InProcessBackend``;
* through the graph, ``sct_learner.bags.demos`` reads the episodes a teleop session recorded
  into a bag.

A transition is ``(obs, action, reward, next_obs, terminated, truncated)``, with observations
clipped to the learner's observation bounds as ``SctGymEnv`` does.
"""
from __future__ import annotations

import dataclasses
from typing import Callable, Iterable, Optional

import numpy as np
import pinocchio as pin

from sct_sim.env import OBS_HIGH, OBS_LOW

from sct_learner.config import DEMO_UNSTEADINESS

#: Outcomes an episode can end with and still be a demonstration (an aborted episode, one the
#: robot stopped answering, has no last step to learn from).
DEMO_OUTCOMES = ('success', 'spill', 'collision', 'timeout', 'failure')


@dataclasses.dataclass
class DemoEpisode:
    """One driven episode, ready to be replayed through the engine."""

    scene: dict
    """Scene frames (name -> pin.SE3) of the episode, as the engine measured them."""
    tool_poses: list
    """Measured tool pose (pin.SE3) at the reset and after each step: len(actions) + 1."""
    actions: list
    """Executed command of each step, one array of the template's inputs."""
    outcome: str
    """How the episode ended (one of DEMO_OUTCOMES)."""
    source: str = ''
    """Where it came from (a bag path and episode id, or 'scripted seed <n>')."""

    def __post_init__(self):
        if len(self.tool_poses) != len(self.actions) + 1:
            raise ValueError(f'demo {self.source or "episode"}: {len(self.tool_poses)} tool '
                             f'poses for {len(self.actions)} actions (need one more pose)')
        if not self.actions:
            raise ValueError(f'demo {self.source or "episode"} has no step')
        if self.outcome not in DEMO_OUTCOMES:
            raise ValueError(f'demo {self.source or "episode"}: outcome {self.outcome!r} is not '
                             f'one of {", ".join(DEMO_OUTCOMES)}')

    @property
    def length(self) -> int:
        return len(self.actions)


def pose_from_observation(observation, target: pin.SE3) -> pin.SE3:
    """World pose of the tool from an SCT observation [x, y, z, rotation vector] of the tool in
    the frame `target` (the inverse of the engine's observation)."""
    o = np.asarray(observation, dtype=float)
    if o.shape != (6,) or not np.all(np.isfinite(o)):
        raise ValueError(f'an observation needs 6 finite values, got {observation!r}')
    return target * pin.SE3(pin.exp3(o[3:]), o[:3].copy())


def replay_engine(condition: str, template: Optional[str] = None,
                  template_parameters: Optional[dict] = None,
                  reward_overrides: Optional[dict] = None):
    """An SctEngine for the condition (and variant) of a learning run, to replay demos with."""
    from sct_core.engine import SctEngine, default_template_for
    from sct_core.loader import load_template
    from sct_core.rewards import make_reward
    tpl = load_template(template or default_template_for(condition), template_parameters)
    return SctEngine(tpl, make_reward(condition, reward_overrides, tpl.target_frame))


def _clip(obs) -> np.ndarray:
    return np.clip(np.asarray(obs, dtype=np.float32), OBS_LOW, OBS_HIGH)


def demo_transitions(demo: DemoEpisode, engine) -> list[tuple]:
    """The episode's transitions with the rewards of ``engine``'s reward function.

    The engine replays the measured poses: its FSM, distances and reward terms are computed
    exactly as when it drove a robot to those poses; the last step gets the episode's outcome.
    """
    from sct_core.rewards import TERMINAL, TRUNCATING, Outcome
    if len(demo.actions[0]) != engine.n_inputs:
        raise ValueError(f'demo {demo.source}: {len(demo.actions[0])} inputs per action, the '
                         f'run\'s template {engine.template.name!r} has {engine.n_inputs}')
    final = Outcome[demo.outcome.upper()]
    ev = engine.reset(demo.tool_poses[0], demo.scene)
    out = []
    for k, action in enumerate(demo.actions):
        plan = engine.plan(list(np.asarray(action, dtype=float)), demo.tool_poses[k], demo.scene)
        last = k == len(demo.actions) - 1
        nxt = engine.evaluate(demo.tool_poses[k + 1], demo.scene,
                              outcome=final if last else Outcome.NONE)
        out.append((_clip(ev.observation), np.asarray(plan.action, dtype=np.float32),
                    float(nxt.reward), _clip(nxt.observation),
                    last and final in TERMINAL, last and final in TRUNCATING))
        ev = nxt
    return out


def all_transitions(demos: Iterable[DemoEpisode], engine) -> list[tuple]:
    return [t for demo in demos for t in demo_transitions(demo, engine)]


@dataclasses.dataclass
class ScriptedPerson:
    """The scripted stand-in for a person at the input device: the sim's scripted pour, in the
    pouring template's 3-D command space (sct_sim.scripted.SctPourScript aimed at the
    template's pour ring on the side the thermos comes from).  ``command(observation, state)``
    is the person's command for the next step.

    The stand-in drives at a person's steady pace, not at full input: a quarter of the full
    input per axis while it moves the thermos, half the full tilt rate while it pours.  That
    is the pace the pouring template's shaped reward (Eq. 10 with R = I) pays for: moving v of
    a full input towards the mug earns 20 x 2.5 cm x v and costs v^2 per step, most at
    v = 0.25.  At full input each step costs twice what it earns, and a learner shown such
    pours unlearns them (test_demos: the stand-in's pours are worth more than standing still).

    ``unsteadiness``: the spread (standard deviation, in units of a full input) of a person's
    hand on the device, added to every input of every command (then clipped to [-1, 1]) from a
    generator seeded by ``reset(seed)``; 0 (the default): the script's exact commands.  A
    person does not drive the same line twice; the exact script does, and its five episodes
    show the learner one narrow tube of states with no way back into it from beside it
    (bench/README.md, "Learning from demonstrations").
    """

    pour_offset: float = 0.025
    pour_height: float = 0.12
    step_translation: float = 0.025
    tilt: float = 0.5
    """Tilt input while pouring (1 = the template's full tilt rate)."""
    speed: float = 0.25
    """Largest input per axis while moving the thermos."""
    unsteadiness: float = 0.0
    """Standard deviation of the noise on each input (see the class doc)."""

    @classmethod
    def for_template(cls, template) -> 'ScriptedPerson':
        p = template.parameters
        missing = [k for k in ('pour_offset', 'pour_height', 'step_translation') if k not in p]
        if missing:
            raise ValueError(f'the scripted person drives the pouring template; template '
                             f'{template.name!r} has no parameter(s) {", ".join(missing)}')
        return cls(p['pour_offset'], p['pour_height'], p['step_translation'])

    def __post_init__(self):
        from sct_sim.scripted import SctPourScript
        if not self.unsteadiness >= 0:
            raise ValueError(f'unsteadiness must be 0 or more, got {self.unsteadiness}')
        self._script = SctPourScript((0.0, self.pour_offset, self.pour_height), self.tilt, 0.0,
                                     self.step_translation, self.speed)
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Start an episode: the unsteadiness's generator from `seed`."""
        self._rng = np.random.default_rng(seed)

    def command(self, observation, state: str) -> np.ndarray:
        a = np.asarray(self._script(observation, state), dtype=float)
        if self.unsteadiness:
            a = np.clip(a + self._rng.normal(0.0, self.unsteadiness, a.shape), -1.0, 1.0)
        return a


def scripted_demos(backend, seeds: Iterable[int], person: Optional[ScriptedPerson] = None,
                   on_episode: Optional[Callable] = None) -> list[DemoEpisode]:
    """One episode per scene seed driven by the scripted person through an InProcessBackend
    (the same template, constraints and safety filter the learner acts through)."""
    if person is None:
        person = ScriptedPerson.for_template(backend.engine.template)
    demos = []
    for i, seed in enumerate(seeds):
        t = backend.reset(-1 - i, int(seed))
        person.reset(int(seed))
        scene = backend.measured()[1]
        poses = [backend.measured()[0]]
        actions = []
        k = 0
        while not (t.terminated or t.truncated):
            a = person.command(t.observation, t.state)
            t = backend.step(-1 - i, k, a)
            actions.append(np.clip(a, -1.0, 1.0))
            poses.append(backend.measured()[0])
            k += 1
        demo = DemoEpisode(scene, poses, actions, t.outcome, f'scripted seed {seed}')
        demos.append(demo)
        if on_episode:
            on_episode(demo)
    return demos


def prefill(buffer, transitions: list[tuple], person: bool = True) -> int:
    """Add transitions to an SB3 replay buffer (a single environment), the last of an episode
    as SB3 stores a final step; returns how many were added."""
    for obs, action, reward, next_obs, terminated, truncated in transitions:
        buffer.add(np.asarray(obs)[None], np.asarray(next_obs)[None], np.asarray(action)[None],
                   np.array([reward], dtype=np.float32), np.array([terminated or truncated]),
                   [{'TimeLimit.truncated': bool(truncated and not terminated),
                     'person': person}])
    return len(transitions)


#: Scene seeds of the scripted demonstrations of a run of seed s: s * 100003 + DEMO_SEED_BASE
#: + i, apart from the run's own episode seeds (s * 100003 + episode).
DEMO_SEED_BASE = 90_000

def scripted_demo_set(backend, run_seed: int, episodes: int,
                      unsteadiness: float = DEMO_UNSTEADINESS) -> tuple[list, list]:
    """(transitions, sources) of `episodes` scripted demonstrations for a run of `run_seed`,
    driven through `backend` (an InProcessBackend of the run's condition and variant) by the
    stand-in with that `unsteadiness`, and rewarded by its engine."""
    if episodes < 1:
        raise ValueError(f'demonstration episodes must be at least 1, got {episodes}')
    seeds = [run_seed * 100003 + DEMO_SEED_BASE + i for i in range(episodes)]
    person = dataclasses.replace(ScriptedPerson.for_template(backend.engine.template),
                                 unsteadiness=unsteadiness)
    demos = scripted_demos(backend, seeds, person)
    return all_transitions(demos, backend.engine), [
        {'source': d.source, 'outcome': d.outcome, 'length': d.length,
         'unsteadiness': unsteadiness} for d in demos]
