"""The sct_engine node over real DDS: step ids, validation counters, drops, timeouts.

The engine under test is the installed executable (`ros2 run sct_core sct_engine`).  The robot
it talks to is a test fixture defined at the bottom of this file and run in its own process: a
kinematic robot that serves /robot/reset and answers every /robot/target_pose with a
RobotState whose tool is exactly at the target.  It stands in for the robot (sim or hardware
bridge), not for the thing under test.
"""
import math
import pathlib
import sys

import numpy as np
import pinocchio as pin
import pytest

MUG = (0.6, 0.1, 0.1)
START = (0.35, -0.2, 0.35)

if __name__ != '__main__':
    import threading
    import time

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rlsct_testing import NodeProcess, Spinner, executable, wait_for
    from sct_msgs.msg import EpisodeOutcome, RobotState, SctAction, SctStatus
    from sct_msgs.srv import ResetEpisode

    from sct_core import Scene, load_template, pose
    from sct_core.ros_conversions import pose_to_se3

    pytestmark = pytest.mark.ros
    POURING = load_template('pouring')
    QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


class Learner:
    """The test's side of the graph: publishes actions, collects statuses and targets."""

    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('test_learner', context=self.ctx)
        self.lock = threading.Lock()
        self.statuses = []
        self.targets = []
        self.action_pub = self.node.create_publisher(SctAction, '/sct/action', QOS)
        self.state_pub = self.node.create_publisher(RobotState, '/robot/state', QOS)
        self.node.create_subscription(SctStatus, '/sct/status', self._on_status, QOS)
        self.node.create_subscription(PoseStamped, '/robot/target_pose', self._on_target, QOS)
        self.reset_client = self.node.create_client(ResetEpisode, '/sct/reset_episode')
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append(msg)

    def _on_target(self, msg):
        with self.lock:
            self.targets.append(msg)

    def connect(self, timeout=30.0):
        assert self.reset_client.wait_for_service(timeout_sec=timeout), 'no /sct/reset_episode'
        wait_for(lambda: self.action_pub.get_subscription_count() > 0
                 and self.state_pub.get_subscription_count() > 0, timeout, what='engine topics')

    def reset(self, episode, seed=0, timeout=20.0, request_id=0):
        future = self.reset_client.call_async(
            ResetEpisode.Request(episode=episode, seed=seed, request_id=request_id))
        wait_for(future.done, timeout, what=f'reset of episode {episode}')
        return future.result()

    def act(self, episode, step, action):
        msg = SctAction(episode=episode, step=step, action=[float(a) for a in action])
        self.action_pub.publish(msg)

    def status(self, episode, step, timeout=10.0):
        def find():
            with self.lock:
                return [s for s in self.statuses if s.episode == episode and s.step == step]
        wait_for(lambda: find(), timeout, what=f'status of episode {episode} step {step}')
        found = find()
        assert len(found) == 1, f'{len(found)} statuses for episode {episode} step {step}'
        return found[0]

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def processes(tmp_path):
    """Start processes (own process group, output in a log); stop them and print their logs."""
    import os
    import pathlib
    procs = []

    def start(argv, label):
        p = NodeProcess([str(a) for a in argv], tmp_path / f'{label}.{len(procs)}.log',
                        dict(os.environ))
        procs.append((label, p))
        return p

    yield start
    for label, p in procs:
        p.stop()
        sys.stdout.write(f'--- {label} ---\n{pathlib.Path(p.log_path).read_text()}\n')


@pytest.fixture
def graph(processes):
    """Start the kinematic robot and the engine; yield (learner, start_fn)."""
    def start(robot_args=(), engine_args=()):
        robot = processes([sys.executable, __file__, '--robot', *robot_args], 'kinematic_robot')
        engine = processes([executable('sct_core', 'sct_engine'), '--ros-args', '-p',
                            'response_timeout:=1.5', *engine_args], 'sct_engine')
        learner.connect()
        return robot, engine

    learner = Learner()
    yield learner, start
    learner.close()


def scene():
    return Scene({'mug_tip': pose(MUG)})


def target_se3(msg):
    return pose_to_se3(msg.pose)


def assert_safe(status, target_msg):
    """The target satisfies every active constraint of the state its step started in."""
    H = target_se3(target_msg)
    state = POURING.states[status.previous_state]
    for name, v in state.violations(H, scene()).items():
        if name == 'pour_ceiling':
            # the ceiling yields to the lifts after it: above it only as high as they need
            lower = pin.SE3(H.rotation, H.translation - (0.0, 0.0, 1e-4))
            assert v <= 1e-6 or max(c.violation(lower, scene()) for c in state.constraints
                                    if c.primitive.lift) > 0.0, f'above the ceiling by {v}'
            continue
        assert v <= 1e-6, f'step {status.step} ({status.previous_state}): {name} violated {v}'


def seek(position, goal):
    return np.clip((np.asarray(goal) - np.asarray(position)) / 0.025, -1.0, 1.0)


def test_actions_answered_with_matching_step_ids(graph):
    learner, start = graph
    start()
    r = learner.reset(1, seed=7)
    assert r.success, r.message
    s0 = r.initial_status
    assert (s0.episode, s0.step, s0.state, s0.template_name) == (1, 0, 'translational',
                                                                 'pouring')
    np.testing.assert_allclose(s0.observation[:3], np.subtract(START, MUG), atol=1e-9)
    position = np.array(START)
    hover = np.array(MUG) + (-0.02, POURING.parameters['pour_offset'] - 0.02,
                            POURING.parameters['pour_height'] + 0.002)   # near the pour ring
    states = []
    for k in range(40):
        a = seek(position, hover)
        if states and states[-1] == 'pour':
            a = (0.0, 1.0, 0.0)
        learner.act(1, k, a)
        s = learner.status(1, k)
        states.append(s.state)
        assert s.reward == pytest.approx(sum(s.reward_terms))
        assert list(s.reward_term_names) == ['distance', 'action_cost', 'terminal']
        assert len(s.observation) == 6 and not s.terminated
        with learner.lock:
            assert len(learner.targets) == k + 1
            target = learner.targets[k]
        assert target.header.frame_id == 'base'
        assert_safe(s, target)
        position = target_se3(target).translation
        # the observation is the pose the robot reached (the target) in the mug tip frame
        np.testing.assert_allclose(s.observation[:3], position - MUG, atol=1e-9)
    assert states[0] == 'translational' and 'tilt' in states and states[-1] == 'pour'
    assert s.actions_clamped == s.actions_rejected == s.messages_dropped == 0
    # a new episode: actions of the old one are dropped
    assert learner.reset(2).success
    learner.act(1, 40, (0.0, 0.0, 0.0))
    learner.act(2, 0, (0.0, 0.0, 0.0))
    s = learner.status(2, 0)
    assert s.state == 'translational' and s.messages_dropped == 1


def test_fuzzed_bad_actions_give_no_unsafe_target(graph):
    learner, start = graph
    start()
    assert learner.reset(1).success
    rng = np.random.default_rng(3)
    position = np.array(START)
    hover = np.array(MUG) + (-0.02, POURING.parameters['pour_offset'] - 0.02,
                            POURING.parameters['pour_height'] + 0.002)
    rejected = clamped = 0
    n_steps = 60
    for k in range(n_steps):
        kind = rng.integers(6)
        a = list(seek(position, hover) + rng.normal(0, 0.3, 3))
        if kind == 0:
            a[rng.integers(3)] = math.nan
        elif kind == 1:
            a[rng.integers(3)] = rng.choice([math.inf, -math.inf])
        elif kind == 2:
            a = list(rng.uniform(-1, 1, rng.choice([0, 1, 2, 4, 6])))
        elif kind == 3:
            a = list(rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(0.1, 12, 3))
        if kind in (0, 1, 2):
            rejected += 1
        elif any(abs(x) > 1.0 for x in a):
            clamped += 1
        learner.act(1, k, a)
        s = learner.status(1, k)
        with learner.lock:
            target = learner.targets[k]
        assert_safe(s, target)
        if kind in (0, 1, 2):   # rejected: the robot holds (the projected) pose
            np.testing.assert_allclose(target_se3(target).translation, position, atol=0.03)
        position = target_se3(target).translation
    assert (s.actions_rejected, s.actions_clamped) == (rejected, clamped)
    assert s.messages_dropped == 0
    assert s.state in ('tilt', 'pour')


def test_stale_duplicate_and_foreign_messages_are_dropped(graph):
    learner, start = graph
    start()
    assert learner.reset(5).success
    learner.act(5, 0, (0.5, 0.0, 0.0))
    s = learner.status(5, 0)
    assert s.messages_dropped == 0
    learner.act(5, 0, (0.5, 0.0, 0.0))        # duplicate
    learner.act(5, 3, (0.5, 0.0, 0.0))        # ahead of the expected step 1
    learner.act(4, 1, (0.5, 0.0, 0.0))        # another episode
    foreign = RobotState(episode=99, step=1)  # a robot state of another episode
    foreign.header.frame_id = 'base'
    learner.state_pub.publish(foreign)
    time.sleep(1.0)
    with learner.lock:
        assert len(learner.statuses) == 1 and len(learner.targets) == 1
    learner.act(5, 1, (0.5, 0.0, 0.0))
    s = learner.status(5, 1)
    assert s.messages_dropped == 4
    with learner.lock:
        assert len(learner.statuses) == 2 and len(learner.targets) == 2


def test_silent_robot_aborts_the_step_and_reset_recovers(graph):
    learner, start = graph
    start(robot_args=('--mute-after', '2'))
    assert learner.reset(1).success
    for k in range(2):
        learner.act(1, k, (0.2, 0.2, 0.0))
        assert not learner.status(1, k).terminated
    t0 = time.monotonic()
    learner.act(1, 2, (0.2, 0.2, 0.0))
    s = learner.status(1, 2, timeout=10.0)
    assert 1.0 < time.monotonic() - t0 < 8.0
    assert s.terminated and s.outcome == EpisodeOutcome.OUTCOME_ABORTED
    learner.act(1, 3, (0.2, 0.2, 0.0))        # the episode has ended: dropped
    assert learner.reset(2).success
    learner.act(2, 0, (0.2, 0.2, 0.0))
    s = learner.status(2, 0)
    assert not s.terminated and s.messages_dropped == 1


def test_streaming_robot_steps_on_its_clock_and_an_event_ends_the_step(graph):
    """A robot streaming states (the sim in real time, the bridge): a step ends step_period of
    the robot's time after the state it was planned from, not at the first answering state; a
    state reporting an event ends it at once; the robot repeating its final state while the
    episode waits for its judgment is neither a drop nor a warning."""
    learner, start = graph
    _, engine = start(robot_args=('--stream', '--collide-at', '3'),
                      engine_args=('-p', 'step_period:=0.1'))
    assert learner.reset(1).success
    for k in range(2):
        sent = time.monotonic()
        learner.act(1, k, (0.2, 0.2, 0.0))
        s = learner.status(1, k)
        # Answering states come every 10 ms from the first tick after the target on; the
        # step waits for the robot's clock (a lock-step answer would take a few ms).
        assert time.monotonic() - sent > 0.05, f'step {k} ended before the step period'
        assert not s.terminated
    learner.act(1, 2, (0.2, 0.2, 0.0))
    s = learner.status(1, 2)
    # The robot stops its clock at the event (as the sim does): the step ends with the
    # event, not with an abort for want of a later state.
    assert s.terminated and s.outcome == EpisodeOutcome.OUTCOME_COLLISION
    assert not s.robot_spill
    time.sleep(1.5)     # the robot repeats its final state while nobody acts
    assert learner.reset(2).success
    learner.act(2, 0, (0.2, 0.2, 0.0))
    s = learner.status(2, 0)
    assert s.messages_dropped == 0 and not s.terminated
    log = engine.output()
    assert 'dropped' not in log and 'WARN' not in log, log
    assert 'episode 1 ended after 3 steps: collision (robot: thermos touched mug)' in log, log


def test_a_spill_in_the_step_of_a_collision_is_flagged_beside_the_outcome(graph):
    """The outcome of a step whose state raises both flags is the collision; the status still
    says the robot spilled, so the learner's log counts the episode as both."""
    learner, start = graph
    start(robot_args=('--collide-at', '2', '--spill-too'))
    assert learner.reset(1).success
    learner.act(1, 0, (0.2, 0.2, 0.0))
    s = learner.status(1, 0)
    assert not s.terminated and not s.robot_spill
    learner.act(1, 1, (0.2, 0.2, 0.0))
    s = learner.status(1, 1)
    assert s.terminated and s.outcome == EpisodeOutcome.OUTCOME_COLLISION and s.robot_spill


def test_a_reset_request_the_robot_leaves_unanswered_is_sent_again(graph):
    """A robot's response can be lost while its side of discovery lags (Fast DDS drops it
    after 100 ms): the engine sends the request again after reset_retry and takes the answer
    to the repeat; with reset_retry 0 the same robot makes the reset fail."""
    learner, start = graph
    _, engine = start(robot_args=('--hold-first-reset',),
                      engine_args=('-p', 'reset_retry:=1.0', '-p', 'reset_timeout:=8.0'))
    began = time.monotonic()
    r = learner.reset(1, seed=3)
    assert r.success, r.message
    assert time.monotonic() - began < 6.0
    assert r.initial_status.episode == 1 and r.initial_status.step == 0
    wait_for(lambda: 'sending the request again' in engine.output(), 5.0, what='the warning')
    learner.act(1, 0, (0.2, 0.0, 0.0))
    assert not learner.status(1, 0).terminated


def test_without_the_retry_an_unanswered_reset_fails_with_the_reason(graph):
    learner, start = graph
    start(robot_args=('--hold-first-reset',),
          engine_args=('-p', 'reset_retry:=0.0', '-p', 'reset_timeout:=3.0'))
    r = learner.reset(1)
    assert not r.success
    assert r.message == '/robot/reset did not answer within 3.0 s'


def test_a_resent_reset_request_is_answered_again_without_a_second_reset(graph):
    """A caller that lost the answer sends the same request_id again: it gets the first
    answer, the robot is not reset again and the episode that has begun to step goes on; a
    new request_id starts the episode again."""
    learner, start = graph
    _, engine = start()
    first = learner.reset(1, seed=3, request_id=77)
    assert first.success and first.message == 'episode 1: kinematic robot, seed 3, reset 1'
    learner.act(1, 0, (0.2, 0.0, 0.0))
    assert not learner.status(1, 0).terminated
    again = learner.reset(1, seed=3, request_id=77)
    assert (again.success, again.message) == (first.success, first.message)
    assert list(again.initial_status.observation) == list(first.initial_status.observation)
    assert 'reset request 0x4d resent, answered again' in engine.output()
    learner.act(1, 1, (0.2, 0.0, 0.0))
    s = learner.status(1, 1)
    assert not s.terminated and s.messages_dropped == 0
    anew = learner.reset(1, seed=3, request_id=78)
    assert anew.success and anew.message == 'episode 1: kinematic robot, seed 3, reset 2'
    learner.act(1, 0, (0.2, 0.0, 0.0))   # the new start steps from 0 again

    def step0():
        with learner.lock:
            return [x for x in learner.statuses if x.episode == 1 and x.step == 0]
    wait_for(lambda: len(step0()) == 2, 10.0, what='step 0 of the episode started again')
    assert not step0()[1].terminated


def test_bad_template_stops_the_node(processes):
    node = processes([executable('sct_core', 'sct_engine'), '--ros-args', '-p',
                      'template:=no_such'], 'sct_engine')
    wait_for(lambda: not node.alive(), 20.0, what='the engine to exit')
    assert node.proc.returncode == 1
    node._log.flush()
    assert "no template named 'no_such'" in pathlib.Path(node.log_path).read_text()


# ----------------------------------------------------------------------------------------
# Test fixture, run as `python test_engine_node.py --robot [--mute-after N] [--stream]
# [--collide-at N] [--hold-first-reset]`: a kinematic robot standing in for the sim / hardware
# bridge.  It answers each target with one state (lock-step), or with --stream publishes a
# state every 10 ms (stamped with its clock) carrying the latest target; with --collide-at N
# it reports a collision at the N-th target and from then on repeats that state, as the sim
# holds after an episode's end; with --hold-first-reset its first reset request is answered
# only after 60 s (a response the engine never gets), the others at once.

def robot_main(argv):
    import time

    import rclpy
    from geometry_msgs.msg import Pose, PoseStamped
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sct_msgs.msg import RobotState
    from sct_msgs.srv import ResetRobot

    mute_after = int(argv[argv.index('--mute-after') + 1]) if '--mute-after' in argv else None
    stream = '--stream' in argv
    collide_at = int(argv[argv.index('--collide-at') + 1]) if '--collide-at' in argv else None
    spill_too = '--spill-too' in argv   # the collision's state also raises the spill flag
    hold_first_reset = '--hold-first-reset' in argv

    def make_pose(p):
        m = Pose()
        m.position.x, m.position.y, m.position.z = p
        m.orientation.w = 1.0
        return m

    class KinematicRobot(Node):
        def __init__(self):
            super().__init__('kinematic_robot')
            qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
            self.episode, self.step, self.tool = 0, 0, make_pose(START)
            self.pub = self.create_publisher(RobotState, '/robot/state', qos)
            self.create_subscription(PoseStamped, '/robot/target_pose', self.on_target, qos)
            self.create_service(ResetRobot, '/robot/reset', self.on_reset,
                                callback_group=ReentrantCallbackGroup())
            self.resets = 0
            self.target_stamp = None
            self.final = None   # the state repeated after a collision
            if stream:
                self.create_timer(0.01, self.on_tick)

        def state(self, target_stamp=None):
            s = RobotState(episode=self.episode, step=self.step, tool_pose=self.tool)
            s.header.stamp = self.get_clock().now().to_msg()
            s.header.frame_id = 'base'
            if target_stamp is not None:
                s.target_stamp = target_stamp
            s.object_names = ['mug_tip']
            s.object_poses = [make_pose(MUG)]
            return s

        def on_reset(self, request, response):
            self.resets += 1
            if hold_first_reset and self.resets == 1:
                held_until = time.monotonic() + 60.0
                while rclpy.ok() and time.monotonic() < held_until:
                    time.sleep(0.05)
            self.episode, self.step, self.tool = request.episode, 0, make_pose(START)
            self.target_stamp = self.final = None
            response.success = True
            response.message = f'kinematic robot, seed {request.seed}, reset {self.resets}'
            response.initial_state = self.state()
            self.pub.publish(response.initial_state)   # also on the topic, as a sim may do
            return response

        def on_target(self, msg):
            if mute_after is not None and self.step >= mute_after or self.final is not None:
                return
            self.tool = msg.pose
            self.step += 1
            self.target_stamp = msg.header.stamp
            if self.step == collide_at:
                self.final = self.state(msg.header.stamp)
                self.final.collision = True
                self.final.spill = spill_too
                self.final.event_detail = 'thermos touched mug'
            if not stream:
                self.pub.publish(self.final or self.state(msg.header.stamp))

        def on_tick(self):
            if self.episode:
                self.pub.publish(self.final or self.state(self.target_stamp))

    rclpy.init()
    node = KinematicRobot()
    try:
        rclpy.spin(node, MultiThreadedExecutor(num_threads=2) if hold_first_reset else None)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    robot_main(sys.argv[1:])
