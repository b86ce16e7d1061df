"""Demonstrations from a bag: the episodes a person drove through teleop (ROS-free).

A demonstration recording (`bringup --record-demos N`) writes every step's SctAction with
``source = SOURCE_PERSON``, the engine's SctStatus and the robot's RobotState.  An episode of
the bag is a demonstration when its statuses run from step 0 without a gap to a status that
ended the episode, every step's action is in the bag and every one is the person's.  It
becomes a ``sct_learner.demos.DemoEpisode``: the scene and the tool pose at the reset from the
episode's last RobotState of step 0 before its first action, the tool pose after each step
from the step's status observation (the tool in the target frame) and that frame's pose, the
executed command from the action.  Episodes that are not demonstrations are listed with the
reason, never used.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from sct_learner.bags.episodes import (ACTION_TOPIC, STATE_TOPIC, STATUS_TOPIC, by_person,
                                       outcome_name)


@dataclasses.dataclass
class _Episode:
    states: list = dataclasses.field(default_factory=list)   # (stamp, RobotState) of step 0
    actions: dict = dataclasses.field(default_factory=dict)  # step -> (stamp, SctAction)
    statuses: dict = dataclasses.field(default_factory=dict)  # step -> SctStatus


def _pose(p):
    from sct_core.msg_poses import xyzquat_to_se3
    return xyzquat_to_se3(p.position.x, p.position.y, p.position.z, p.orientation.x,
                          p.orientation.y, p.orientation.z, p.orientation.w)


def demos_from_messages(messages, target_frame: str = 'mug_tip', source: str = 'bag'):
    """(demos, skipped) from (topic, stamp_ns, msg): DemoEpisodes in episode order and
    'episode <id>: <reason>' for every episode that is not a demonstration."""
    from sct_learner.demos import DEMO_OUTCOMES, DemoEpisode, pose_from_observation
    episodes: dict[int, _Episode] = {}
    for topic, stamp, msg in messages:
        ep = episodes.setdefault(int(msg.episode), _Episode())
        if topic == STATE_TOPIC and int(msg.step) == 0:
            ep.states.append((stamp, msg))
        elif topic == ACTION_TOPIC:
            ep.actions.setdefault(int(msg.step), (stamp, msg))
        elif topic == STATUS_TOPIC:
            ep.statuses.setdefault(int(msg.step), msg)
    demos, skipped = [], []
    for eid in sorted(episodes):
        ep = episodes[eid]
        why = ''
        steps = []
        for k in range(len(ep.statuses)):
            if k not in ep.statuses:
                why = f'no status of step {k}'
                break
            steps.append(ep.statuses[k])
            if steps[-1].terminated or steps[-1].truncated:
                break
        if not why and not steps:
            why = 'no status'
        elif not why and not (steps[-1].terminated or steps[-1].truncated):
            why = 'it did not end in the bag'
        outcome = outcome_name(steps[-1].outcome) if steps and not why else ''
        if not why and outcome not in DEMO_OUTCOMES:
            why = f'it ended {outcome}'
        if not why:
            missing = [k for k in range(len(steps)) if k not in ep.actions]
            policy = [k for k in range(len(steps)) if k in ep.actions and
                      not by_person(ep.actions[k][1])]
            if missing:
                why = f'the actions of steps {missing[:5]} are not in the bag'
            elif policy:
                why = (f'{len(policy)} of its {len(steps)} steps were the policy\'s (first: '
                       f'step {policy[0]})')
        first_action = ep.actions[0][0] if 0 in ep.actions else None
        before = [m for stamp, m in ep.states if first_action is None or stamp <= first_action]
        if not why and not before:
            why = 'no robot state of its reset before its first action'
        if why:
            skipped.append(f'episode {eid}: {why}')
            continue
        state = before[-1]
        if len(state.object_names) != len(state.object_poses):
            skipped.append(f'episode {eid}: robot state with {len(state.object_names)} names '
                           f'for {len(state.object_poses)} poses')
            continue
        scene = {n: _pose(p) for n, p in zip(state.object_names, state.object_poses)}
        if target_frame not in scene:
            skipped.append(f'episode {eid}: the scene has no frame {target_frame!r} '
                           f'({", ".join(sorted(scene))})')
            continue
        poses = [_pose(state.tool_pose)] + [
            pose_from_observation(s.observation, scene[target_frame]) for s in steps]
        actions = [list(ep.actions[k][1].action) for k in range(len(steps))]
        demos.append(DemoEpisode(scene, poses, actions, outcome, f'{source} episode {eid}'))
    return demos, skipped


def demos_from_bag(bag, target_frame: str = 'mug_tip'):
    """(demos, skipped) of a recorded bag (see the module docstring)."""
    from .reader import iter_decoded
    bag = Path(bag)
    if not bag.exists():
        raise ValueError(f'demonstration bag {bag} does not exist')
    return demos_from_messages(iter_decoded(bag, (ACTION_TOPIC, STATUS_TOPIC, STATE_TOPIC)),
                               target_frame, str(bag))
