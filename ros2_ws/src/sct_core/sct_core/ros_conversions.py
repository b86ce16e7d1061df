"""geometry_msgs <-> pin.SE3 for the nodes (imports message types, never rclpy)."""
from __future__ import annotations

import pinocchio as pin
from geometry_msgs.msg import Pose

from sct_core.msg_poses import se3_to_xyzquat, xyzquat_to_se3


def pose_to_se3(msg: Pose) -> pin.SE3:
    """pin.SE3 of a geometry_msgs/Pose; ValueError for NaN, inf or a zero quaternion."""
    p, q = msg.position, msg.orientation
    return xyzquat_to_se3(p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def se3_to_pose(pose: pin.SE3, msg: Pose | None = None) -> Pose:
    """Fill (or create) a geometry_msgs/Pose from a pin.SE3."""
    msg = msg if msg is not None else Pose()
    x, y, z, qx, qy, qz, qw = se3_to_xyzquat(pose)
    msg.position.x, msg.position.y, msg.position.z = x, y, z
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = qx, qy, qz, qw
    return msg
