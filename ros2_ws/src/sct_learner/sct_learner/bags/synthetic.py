"""A synthetic RL-SCT message stream with the graph's topics, types and per-step pattern.

For tests, benchmarks and demos of recording, replay and analysis without the sim and the
engine.  Each step of an episode produces what the graph publishes for it: the learner's
SctAction, the engine's PoseStamped target, the sim's RobotState (joint state, tool and mug
poses) and the engine's SctStatus (pouring template: Translational -> Tilt -> Pour, shaped
reward and its terms, observation, acted constraints); an episode ends with the sim's
EpisodeOutcome.  Messages are rosbags message objects (serialize with `to_cdr`).  The numbers
follow a simple approach-and-pour profile; they are not physics.  Never imports rclpy.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .typestore import GRAPH_TOPICS, convert_message, default_typestore, types_from_package

STATES = ('Translational', 'Tilt', 'Pour')
CONSTRAINTS = {'Translational': ('above_table', 'upright'),
               'Tilt': ('above_table', 'tilt_towards_mug'),
               'Pour': ('above_table', 'above_mug', 'tilt_bound')}
OUTCOMES = {'success': 1, 'spill': 2, 'collision': 3, 'timeout': 4}
JOINTS = tuple(f'iiwa_joint_{i}' for i in range(1, 8))


@dataclasses.dataclass
class SyntheticParams:
    """Shape of the synthetic run."""

    episodes: int = 3
    """Episodes in the run."""
    max_steps: int = 40
    """Step limit (an episode that reaches it ends with 'timeout')."""
    outcome_weights: tuple[float, float, float, float] = (0.55, 0.2, 0.1, 0.15)
    """Probabilities of success, spill, collision, timeout."""
    first_episode: int = 1
    """Id of the first episode."""


@dataclasses.dataclass(frozen=True)
class StreamMessage:
    """One message of the stream: topic, rosbags type name and message object."""

    topic: str
    msgtype: str
    msg: object
    episode: int
    step: int


def synthetic_run(rng: np.random.Generator, params: SyntheticParams | None = None,
                  clock_ns: Callable[[], int] | None = None) -> Iterator[StreamMessage]:
    """The message stream of a synthetic run, in publication order.

    `clock_ns` gives the header stamps (default: a counter advancing 10 ms per message).
    """
    params = params or SyntheticParams()
    if params.episodes < 0 or params.max_steps < 1:
        raise ValueError(f'episodes must be >= 0 and max_steps >= 1, got {params}')
    weights = np.asarray(params.outcome_weights, dtype=float)
    if weights.shape != (4,) or np.any(weights < 0) or not weights.sum() > 0:
        raise ValueError(f'outcome_weights must be 4 non-negative numbers, got '
                         f'{params.outcome_weights!r}')
    ts = default_typestore()
    T = ts.types
    counter = [1_700_000_000_000_000_000]

    def tick():
        counter[0] += 10_000_000
        return counter[0]

    clock = clock_ns or tick

    def header(frame=''):
        ns = clock()
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame)

    def pose(p, q=(0.0, 0.0, 0.0, 1.0)):
        return T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T['geometry_msgs/msg/Quaternion'](x=float(q[0]), y=float(q[1]),
                                                           z=float(q[2]), w=float(q[3])))

    names = list(OUTCOMES)
    for k in range(params.episodes):
        episode = params.first_episode + k
        outcome = names[int(rng.choice(4, p=weights / weights.sum()))]
        length = (params.max_steps if outcome == 'timeout'
                  else int(rng.integers(max(1, params.max_steps // 3), params.max_steps + 1)))
        mug = np.array([0.55, 0.0, 0.1]) + rng.uniform(-0.05, 0.05, 3) * [1, 1, 0]
        tool = mug + np.array([-0.25, 0.15, 0.30]) + rng.uniform(-0.03, 0.03, 3)
        q = rng.uniform(-1.0, 1.0, 7)
        state, d_prev, tilt = 'Translational', float(np.linalg.norm(tool - mug)), 0.0
        for step in range(length):
            action = rng.uniform(-1.0, 1.0, 3)
            yield StreamMessage('/sct/action', GRAPH_TOPICS['/sct/action'], T[
                'sct_msgs/msg/SctAction'](header=header(), episode=episode, step=step,
                                         action=action.astype(np.float64), source=0),
                                episode, step)
            # Approach the mug, then tilt: a smooth profile with some noise.
            progress = (step + 1) / length
            target = mug + (tool - mug) * (1.0 - progress) ** 1.5 + rng.normal(0, 0.002, 3)
            target_header = header('base')
            yield StreamMessage('/robot/target_pose', GRAPH_TOPICS['/robot/target_pose'], T[
                'geometry_msgs/msg/PoseStamped'](header=target_header, pose=pose(target)),
                episode, step)
            q = q + rng.normal(0, 0.01, 7)
            final = step == length - 1
            yield StreamMessage('/robot/state', GRAPH_TOPICS['/robot/state'], T[
                'sct_msgs/msg/RobotState'](
                    header=header('base'), episode=episode, step=step + 1,
                    target_stamp=target_header.stamp, tool_pose=pose(target),
                    object_names=['mug_tip'], object_poses=[pose(mug)],
                    joint_state=T['sensor_msgs/msg/JointState'](
                        header=header('base'), name=list(JOINTS), position=q.copy(),
                        velocity=rng.normal(0, 0.05, 7), effort=rng.normal(0, 5.0, 7)),
                    collision=final and outcome == 'collision',
                    spill=final and outcome == 'spill',
                    success=final and outcome == 'success',
                    timeout=final and outcome == 'timeout',
                    event_detail=(f'synthetic {outcome}' if final and outcome != 'timeout'
                                  else '')), episode, step)
            previous = state
            d = float(np.linalg.norm(target - mug))
            if state == 'Translational' and d < 0.15:
                state = 'Tilt'
            elif state == 'Tilt' and d < 0.04:
                state = 'Pour'
            if state == 'Pour':
                tilt = min(2.0, tilt + 0.2)
            distance = tilt if state == 'Pour' else d
            shaping = 20.0 * (d_prev - distance) if state == previous else 0.0
            effort = -float(action @ action)
            terminal = 0.0
            if final and outcome == 'success':
                terminal = 20.0
            elif final and outcome == 'collision':
                terminal = -20.0
            d_prev = distance
            acted = [c for c in CONSTRAINTS[previous] if rng.random() < 0.3]
            obs = np.concatenate([target - mug, rng.normal(0, 0.1, 3)]).astype(np.float64)
            yield StreamMessage('/sct/status', GRAPH_TOPICS['/sct/status'], T[
                'sct_msgs/msg/SctStatus'](
                    header=header(), episode=episode, step=step, template_name='pouring',
                    state=state, previous_state=previous, transition_distance=distance,
                    reward=shaping + effort + terminal,
                    reward_term_names=['distance', 'action', 'terminal'],
                    reward_terms=np.array([shaping, effort, terminal]),
                    observation=obs, constraint_active=bool(acted), constraints_acted=acted,
                    terminated=final and outcome != 'timeout', truncated=final and
                    outcome == 'timeout', outcome=OUTCOMES[outcome] if final else 0,
                    robot_spill=final and outcome == 'spill',
                    actions_clamped=0, actions_rejected=0, messages_dropped=0),
                episode, step)
        yield StreamMessage('/sct/episode_outcome', GRAPH_TOPICS['/sct/episode_outcome'], T[
            'sct_msgs/msg/EpisodeOutcome'](header=header(), episode=episode,
                                          outcome=OUTCOMES[outcome], source='sim',
                                          note=f'synthetic {outcome}', steps=length),
            episode, length)


def to_cdr(message: StreamMessage, typestore=None) -> bytes:
    """CDR bytes of a stream message (what an rclpy publisher sends for it)."""
    store = typestore if typestore is not None else default_typestore()
    return bytes(store.serialize_cdr(message.msg, message.msgtype))


def typestore_with_definition(msgtype: str, definition: str):
    """Jazzy + installed sct_msgs types with `msgtype` defined by the .msg text `definition`
    instead: the types of an sct_msgs of another version, for writing the bags it recorded."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = types_from_package('sct_msgs')
    types.update(get_types_from_msg(definition, msgtype))
    store.register(types)
    return store


def write_stream(path, messages: Iterable[StreamMessage], typestore=None, first_ns: int = 10**9,
                 period_ns: int = 10**6):
    """A complete bag of a stream, the graph's topics, written with `typestore`'s definitions
    (default: the installed ones); a message is converted to that store's definition of its
    type first.  The i-th message is stamped first_ns + i period_ns."""
    from .writer import BagWriter
    store = typestore if typestore is not None else default_typestore()
    with BagWriter(path, typestore=store) as bag:
        for topic, msgtype in GRAPH_TOPICS.items():
            bag.add_topic(topic, msgtype)
        for i, m in enumerate(messages):
            msg = convert_message(m.msg, store, m.msgtype)
            bag.write(m.topic, first_ns + i * period_ns,
                      bytes(store.serialize_cdr(msg, m.msgtype)))
    return Path(path)
