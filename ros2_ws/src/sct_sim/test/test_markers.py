"""Scene markers: the arm from pinocchio forward kinematics, the thermos at the tool, table,
mug, the target and the SCT text (the library, no ROS); and the sim node publishing them."""
import threading
import time

import numpy as np
import pinocchio as pin
import pytest

from sct_sim import robot
from sct_sim.markers import SceneMarkers
from sct_sim.safety_filter import SceneObstacles, iiwa14_geometry


@pytest.fixture(scope='module')
def scene():
    model = robot.build_pinocchio_model()
    return model, SceneMarkers(model, iiwa14_geometry(model))


def by_namespace(shapes):
    out = {}
    for s in shapes:
        out.setdefault(s.namespace, []).append(s)
    return out


def test_the_thermos_follows_the_tool_frame_of_forward_kinematics(scene):
    model, markers = scene
    data = model.createData()
    for q in (robot.READY, robot.HOME, robot.READY + np.array([0.3, -0.2, 0.1, 0.2, 0.4, 0.5, 1])):
        pin.framesForwardKinematics(model, data, q)
        tip = data.oMf[model.getFrameId(robot.TOOL_FRAME)]
        (thermos,) = by_namespace(markers.robot(q))['thermos']
        centre = np.array(thermos.position)
        axis = pin.Quaternion(np.array(thermos.orientation)).matrix()[:, 2]
        # The tip lies on the cylinder's axis, at one end of it.
        offset = tip.translation - centre
        assert np.linalg.norm(np.cross(offset, axis)) < 1e-9
        assert abs(abs(offset @ axis) - thermos.scale[2] / 2) < 1e-9
        assert np.allclose(thermos.rgba, (0.75, 0.78, 0.82, 1.0))


def test_arm_links_move_with_the_joints(scene):
    model, markers = scene
    before = by_namespace(markers.robot(robot.READY))
    q = robot.READY.copy()
    q[3] += 0.5                      # the elbow: links 4 and beyond move, 1-3 do not
    after = by_namespace(markers.robot(q))
    assert len(before['arm']) == len(after['arm']) == 20     # 6 capsules (3 each) + 2 cylinders
    moved = [not np.allclose(a.position, b.position) for a, b in zip(before['arm'], after['arm'])]
    # (link 4's far capsule cap sits on the elbow axis and stays)
    assert not any(moved[:10]) and moved[10] and all(moved[12:])
    with pytest.raises(ValueError, match='joint positions must be 7 finite values'):
        markers.robot(np.full(7, np.nan))


def test_scene_target_and_sct_text(scene):
    _, markers = scene
    ob = SceneObstacles()
    mug_tip = pin.SE3(np.eye(3), np.array([0.62, 0.05, ob.mug_height]))
    target = pin.SE3(pin.utils.rotate('x', 0.4), np.array([0.5, 0.1, 0.35]))
    shapes = by_namespace(markers.shapes(robot.READY, mug_tip, target, 'Pour',
                                         ['above_mug', 'tilt_bound']))
    (table,) = shapes['table']
    assert table.scale == (*ob.table_size, ob.table_thickness)
    assert table.position[2] + table.scale[2] / 2 == pytest.approx(ob.table_top)
    (mug,) = shapes['mug']
    assert mug.position == pytest.approx((0.62, 0.05, ob.mug_height / 2))
    sphere, arrow = shapes['target']
    assert sphere.position == pytest.approx(tuple(target.translation))
    direction = pin.Quaternion(np.array(arrow.orientation)).matrix()[:, 0]
    assert direction == pytest.approx(target.rotation[:, 2])     # along the thermos' axis
    (text,) = shapes['sct']
    assert text.text == 'SCT state: Pour\nconstraints acted: above_mug, tilt_bound'
    assert shapes['thermos'][0].rgba == (0.95, 0.2, 0.2, 1.0)   # a constraint acted
    quiet = by_namespace(markers.shapes(robot.READY, mug_tip))
    assert 'target' not in quiet and 'sct' not in quiet


@pytest.mark.ros
def test_sim_node_publishes_the_scene_in_the_base_frame(ros_node):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rlsct_testing import Spinner, call_service, wait_for
    from sct_core.ros_conversions import pose_to_se3, se3_to_pose
    from sct_msgs.msg import SctStatus
    from sct_msgs.srv import ResetRobot
    from visualization_msgs.msg import Marker, MarkerArray

    ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep')
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('marker_probe', context=ctx)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    arrays, lock = [], threading.Lock()

    def keep(msg):
        with lock:
            arrays.append(msg)
    node.create_subscription(MarkerArray, '/scene/markers', keep, qos)
    target_pub = node.create_publisher(PoseStamped, '/robot/target_pose', qos)
    status_pub = node.create_publisher(SctStatus, '/sct/status', qos)
    client = node.create_client(ResetRobot, '/robot/reset')
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = Spinner(executor)
    try:
        assert client.wait_for_service(timeout_sec=30)
        wait_for(lambda: target_pub.get_subscription_count() and
                 status_pub.get_subscription_count(), 30, what='the sim to subscribe')
        reset = call_service(client, ResetRobot.Request(episode=1, seed=3), what='the reset')
        wait_for(lambda: len(arrays) >= 1, 10, what='markers after the reset')
        status_pub.publish(SctStatus(episode=1, step=0, state='Translational',
                                     constraints_acted=['above_table']))
        tool = pose_to_se3(reset.initial_state.tool_pose)
        goal = pin.SE3(tool.rotation, tool.translation + np.array([0.0, 0.0, 0.02]))
        target = PoseStamped()
        target.header.frame_id = 'base'
        target.header.stamp.sec = 5
        se3_to_pose(goal, target.pose)
        time.sleep(0.3)              # the status reaches the sim before the target
        target_pub.publish(target)
        wait_for(lambda: len(arrays) >= 2, 10, what='markers after a step')
    finally:
        spinner.stop()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    first, last = arrays[0], arrays[-1]
    assert {m.header.frame_id for a in arrays for m in a.markers} == {'base'}
    assert {m.ns for m in first.markers} == {'arm', 'tool', 'thermos', 'table', 'mug'}
    kinds = {m.ns: m.type for m in last.markers}
    assert kinds['target'] in (Marker.SPHERE, Marker.ARROW) and kinds['sct'] == \
        Marker.TEXT_VIEW_FACING
    text = next(m.text for m in last.markers if m.ns == 'sct')
    assert text == 'SCT state: Translational\nconstraints acted: above_table'
    sphere = next(m for m in last.markers if m.ns == 'target' and m.type == Marker.SPHERE)
    assert (sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z) == \
        pytest.approx(tuple(goal.translation), abs=1e-9)
