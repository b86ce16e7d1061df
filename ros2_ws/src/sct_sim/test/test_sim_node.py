"""The sim node over real rclpy/DDS: reset, lock-step steps with matching ids, the automatic
judge, holding after the end, and the real-time mode."""
import subprocess
import threading
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sct_core.msg_poses import message_roundtrip
from sct_core.ros_conversions import pose_to_se3, se3_to_pose
from sct_msgs.msg import EpisodeOutcome, RobotState
from sct_msgs.srv import ResetRobot

from rlsct_testing import Spinner, call_service, executable, wait_for
from sct_sim.pouring import PouringSim

pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)


class Probe:
    """Plays the SCT engine: resets the robot, sends targets, records what comes back."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('sim_probe', context=self.context)
        self.lock = threading.Lock()
        self.states, self.outcomes, self.clocks = [], [], []
        n = self.node
        self.pub = n.create_publisher(PoseStamped, '/robot/target_pose', QOS)
        n.create_subscription(RobotState, '/robot/state', self._keep(self.states), QOS)
        n.create_subscription(EpisodeOutcome, '/sct/episode_outcome', self._keep(self.outcomes),
                              QOS)
        n.create_subscription(Clock, '/clock', self._keep(self.clocks), QOS)
        self.reset_client = n.create_client(ResetRobot, '/robot/reset')
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self.spinner = Spinner(self.executor)
        self.stamp = 1000

    def _keep(self, store):
        def callback(msg):
            with self.lock:
                store.append(msg)
        return callback

    def reset(self, episode, seed):
        assert self.reset_client.wait_for_service(timeout_sec=30.0)
        wait_for(lambda: self.pub.get_subscription_count() > 0, 30.0, what='sim subscription')
        return call_service(self.reset_client, ResetRobot.Request(episode=episode, seed=seed),
                            what='/robot/reset answer')

    def send(self, pose, frame='base'):
        self.stamp += 1
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp.sec = self.stamp
        se3_to_pose(pose, msg.pose)
        self.pub.publish(msg)
        return msg.header.stamp

    def answer(self, stamp, timeout=20.0):
        """The RobotState whose target_stamp is `stamp`."""
        def find():
            with self.lock:
                for s in self.states:
                    if (s.target_stamp.sec, s.target_stamp.nanosec) == (stamp.sec, stamp.nanosec):
                        return s
            return None
        wait_for(lambda: find() is not None, timeout, what=f'state answering {stamp.sec}')
        return find()

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def test_sim_help_exits_cleanly():
    out = subprocess.run([str(executable('sct_sim', 'sim')), '--help'], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and 'lockstep' in out.stdout


def test_lockstep_reset_and_steps_match_the_library(ros_node, probe):
    ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep', '-p', 'max_steps:=40')
    reply = probe.reset(7, 11)
    assert reply.success, reply.message
    init = reply.initial_state
    assert (init.episode, init.step) == (7, 0)
    assert init.header.frame_id == 'base' and list(init.object_names) == ['mug_tip']
    assert list(init.joint_state.name) == [f'joint{i}' for i in range(1, 8)]
    assert not (init.collision or init.spill or init.success or init.timeout)

    # The same library in this process, fed the same targets through the same conversion.
    local = PouringSim()
    expected = local.reset(11)
    assert pose_to_se3(init.tool_pose).isApprox(message_roundtrip(expected.tool_pose), 1e-12)

    pose = pose_to_se3(init.tool_pose)
    for step in range(1, 6):
        target = pin.SE3(pose.rotation, pose.translation + np.array([0.0, -0.02, -0.01]))
        stamp = probe.send(target)
        state = probe.answer(stamp)
        assert (state.episode, state.step) == (7, step)
        expected = local.step(message_roundtrip(target))
        got = pose_to_se3(state.tool_pose)
        assert np.array_equal(got.translation, message_roundtrip(expected.tool_pose).translation)
        assert np.array_equal(np.array(state.joint_state.position), expected.q)
        pose = got
    # /clock carries the simulated time the states are stamped with: 0.3 s of settling after
    # the reset, then 0.1 s per step.
    with probe.lock:
        clocks = {(c.clock.sec, c.clock.nanosec) for c in probe.clocks}
        mine = [s for s in probe.states if s.episode == 7]
    stamps = [(s.header.stamp.sec, s.header.stamp.nanosec) for s in mine]
    assert all(stamp in clocks for stamp in stamps)
    seconds = [sec + nsec * 1e-9 for sec, nsec in stamps]
    assert seconds == pytest.approx([0.3 + 0.1 * k for k in range(len(seconds))], abs=1e-6)


def test_a_repeated_reset_before_the_first_step_is_answered_again(ros_node, probe):
    # A client whose first answer was lost sends the same request again: same answer, the
    # episode neither restarted nor reported as aborted.
    ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep')
    first = probe.reset(2, 9)
    again = probe.reset(2, 9)
    assert again.success and again.initial_state == first.initial_state
    pose = pose_to_se3(first.initial_state.tool_pose)
    lowered = pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, -0.01]))
    assert probe.answer(probe.send(lowered)).step == 1
    time.sleep(0.3)
    assert probe.outcomes == []
    # After a step the same request is a new start of the episode: the one under way ends as
    # aborted.
    restart = probe.reset(2, 9)
    assert restart.success and restart.initial_state.step == 0
    wait_for(lambda: len(probe.outcomes) == 1, 10.0, what='the aborted outcome')
    assert (probe.outcomes[0].episode, probe.outcomes[0].outcome) == \
        (2, EpisodeOutcome.OUTCOME_ABORTED)


def test_the_judge_reports_a_collision_once_and_the_sim_then_holds(ros_node, probe):
    ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep')
    reply = probe.reset(3, 5)
    assert reply.success
    pose = pose_to_se3(reply.initial_state.tool_pose)
    ended = None
    for _ in range(30):                                 # straight down into the table
        target = pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, -0.025]))
        state = probe.answer(probe.send(target))
        pose = pose_to_se3(state.tool_pose)
        if state.collision:
            ended = state
            break
    assert ended is not None and 'touched table' in ended.event_detail
    wait_for(lambda: len(probe.outcomes) >= 1, 10.0, what='episode outcome')
    out = probe.outcomes[0]
    assert (out.episode, out.outcome, out.source) == (3, EpisodeOutcome.OUTCOME_COLLISION, 'sim')
    assert out.steps == ended.step and 'table' in out.note
    # Further targets are answered by holding: same pose, same time, step still counting.
    for k in range(1, 4):
        lifted = pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, 0.05]))
        held = probe.answer(probe.send(lifted))
        assert held.step == ended.step + k and held.collision
        assert held.header.stamp == ended.header.stamp
        assert pose_to_se3(held.tool_pose).isApprox(pose, 1e-12)
    time.sleep(0.3)
    assert len(probe.outcomes) == 1
    # A new episode starts clean.
    reply = probe.reset(4, 5)
    assert reply.success and reply.initial_state.episode == 4
    assert not reply.initial_state.collision


def test_bad_targets_are_answered_with_the_reason(ros_node, probe):
    ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep')
    reply = probe.reset(1, 2)
    pose = pose_to_se3(reply.initial_state.tool_pose)
    state = probe.answer(probe.send(pose, frame='world'))
    assert state.step == 1 and "frame 'world'" in state.event_detail
    far = pin.SE3(pose.rotation, np.array([1.8, 0.0, 0.3]))
    state = probe.answer(probe.send(far))
    assert state.step == 2 and 'out of reach' in state.event_detail
    assert pose_to_se3(state.tool_pose).isApprox(pose, 1e-3)


def test_realtime_mode_ticks_on_the_wall_clock(ros_node, probe):
    ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=realtime')
    reply = probe.reset(2, 8)
    assert reply.success
    pose = pose_to_se3(reply.initial_state.tool_pose)
    target = pin.SE3(pose.rotation, pose.translation + np.array([0.0, -0.02, 0.0]))
    stamp = probe.send(target)
    probe.answer(stamp)
    start = time.monotonic()
    time.sleep(1.0)
    elapsed = time.monotonic() - start
    with probe.lock:
        answering = [s for s in probe.states if s.episode == 2 and s.target_stamp == stamp]
    assert all(s.step == 1 for s in answering)
    # About one state per 10 ms tick while the wall clock runs (lenient: a loaded machine).
    assert 0.3 * elapsed * 100 <= len(answering) <= 1.5 * elapsed * 100 + 10
    moved = pose_to_se3(answering[-1].tool_pose)
    assert np.linalg.norm(moved.translation - target.translation) < 2e-3
