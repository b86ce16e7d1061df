"""Round trip of every sct_msgs type between two real rclpy nodes in separate processes."""
import math
import os
import pathlib
import sys
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from geometry_msgs.msg import Pose
from sct_msgs.msg import EpisodeOutcome, RobotState, SctAction, SctStatus
from sct_msgs.srv import ResetEpisode, ResetRobot

from rlsct_testing import NodeProcess, wait_for

pytestmark = pytest.mark.ros
QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def _pose(x, y, z, qw=1.0, qx=0.0, qy=0.0, qz=0.0):
    p = Pose()
    p.position.x, p.position.y, p.position.z = x, y, z
    p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z = qw, qx, qy, qz
    return p


def _samples():
    action = SctAction(episode=7, step=41, action=[0.25, -1.0, math.pi / 4])
    action.header.frame_id = 'policy'
    state = RobotState(episode=7, step=42, object_names=['mug_tip', 'table'],
                       tool_pose=_pose(0.5, -0.1, 0.4, 0.5, 0.5, 0.5, 0.5),
                       object_poses=[_pose(0.6, 0.0, 0.1), _pose(0.6, 0.0, 0.0)],
                       collision=False, spill=True, success=False, timeout=True,
                       event_detail='ball_1 on the table')
    state.header.frame_id = 'base'
    state.target_stamp.sec, state.target_stamp.nanosec = 12, 345
    state.joint_state.name = [f'joint{i}' for i in range(1, 8)]
    state.joint_state.position = [0.1 * i for i in range(7)]
    status = SctStatus(episode=7, step=41, template_name='pouring', state='Tilt',
                       previous_state='Translational', transition_distance=0.123,
                       reward=-0.5, reward_term_names=['distance', 'action'],
                       reward_terms=[0.2, -0.7], observation=[0.1, 0.2, 0.3, 0.0, 0.1, 0.0],
                       constraint_active=True, constraints_acted=['above_table'],
                       terminated=False, truncated=True, outcome=EpisodeOutcome.OUTCOME_TIMEOUT,
                       robot_spill=True,
                       actions_clamped=3, actions_rejected=1, messages_dropped=2)
    outcome = EpisodeOutcome(episode=7, outcome=EpisodeOutcome.OUTCOME_SPILL, source='operator',
                             note='one ball on the table', steps=42)
    return {'SctAction': action, 'RobotState': state, 'SctStatus': status,
            'EpisodeOutcome': outcome}


@pytest.fixture
def echo(tmp_path):
    script = pathlib.Path(__file__).with_name('echo_node.py')
    proc = NodeProcess([sys.executable, str(script)], tmp_path / 'echo.log', dict(os.environ))
    wait_for(lambda: 'echo ready' in proc.output() or not proc.alive(), 30, what='echo node')
    assert proc.alive(), proc.output()
    yield proc
    assert proc.stop() is not None


@pytest.fixture
def client_node():
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('roundtrip_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)


@pytest.mark.parametrize('name', ['SctAction', 'RobotState', 'SctStatus', 'EpisodeOutcome'])
def test_message_round_trip(echo, client_node, name):
    node, executor = client_node
    sent = _samples()[name]
    received = []
    pub = node.create_publisher(type(sent), f'/roundtrip/{name}', QOS)
    node.create_subscription(type(sent), f'/roundtrip/{name}/echo', received.append, QOS)
    deadline = time.monotonic() + 30
    # Publish until the echo comes back: discovery between processes takes a moment.
    while not received and time.monotonic() < deadline:
        pub.publish(sent)
        executor.spin_once(timeout_sec=0.2)
    assert received, f'no echo of {name} within 30 s'
    assert received[0] == sent


@pytest.mark.parametrize('srv_type', [ResetEpisode, ResetRobot])
def test_service_round_trip(echo, client_node, srv_type):
    node, executor = client_node
    client = node.create_client(srv_type, f'/roundtrip/{srv_type.__name__}')
    assert client.wait_for_service(timeout_sec=30), f'{srv_type.__name__} not served'
    request = srv_type.Request(episode=12, seed=-3)
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=30)
    response = future.result()
    assert response is not None, 'no response within 30 s'
    assert response.success and response.message == 'episode 12 seed -3'
    inner = getattr(response, 'initial_status', None) or response.initial_state
    assert inner.episode == 12


def test_outcome_enum_values_are_distinct():
    values = {v for k, v in vars(EpisodeOutcome).items() if k.startswith('OUTCOME_')}
    assert len(values) == 7 and EpisodeOutcome.OUTCOME_NONE == 0
