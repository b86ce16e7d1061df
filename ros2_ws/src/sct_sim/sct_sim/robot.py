"""Pinocchio model of the iiwa 14 with its thermos tip, built from the project's MJCF file.

pinocchio reads ``models/iiwa14.xml`` directly (the file is self-contained, the arm is its first
worldbody body).  The tool is a separate file attached in MuJoCo at the flange, so its tip frame
is added here as an operational frame on joint 7.  The simulation passes the placement measured
in its compiled MuJoCo scene; without one it comes from ``thermos.xml`` read by pinocchio
(:func:`tool_placement_from_mjcf`), which needs no MuJoCo (the hardware bridge).  Both give the
same tool point (tested).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from sct_sim import scene as scene_mod

#: Joint velocity limits (rad/s), KUKA brochure via Drake iiwa_description (85, 85, 100, 75,
#: 130, 135, 135 deg/s).  MJCF has no velocity-limit field, so they live here.
VELOCITY_LIMITS = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])
#: Torque limits (N m); also in iiwa14.xml as actuatorfrcrange.
TORQUE_LIMITS = np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0])
#: The "home" keyframe of iiwa14.xml.
HOME = np.array([0.0, 0.785398, 0.0, -1.5708, 0.0, 0.0, 0.0])
#: A comfortable posture holding the thermos upright in front of the robot (flange along +x,
#: elbow up); the IK pulls the redundant degree of freedom towards it.
READY = np.array([0.0, 0.55, 0.0, -1.75, 0.0, -0.85, 0.0])
#: Wrist centre (where the axes of joints 5, 6 and 7 meet) in the link7 frame, and shoulder
#: centre (axes 1, 2 and 3) in the base frame; upper arm 0.42 m, forearm 0.40 m.
WRIST_IN_LINK7 = np.array([0.0, 0.0, -0.081])
SHOULDER = np.array([0.0, 0.0, 0.36])
UPPER_ARM = 0.42
FOREARM = 0.40
TOOL_FRAME = 'thermos_tip'


def tool_placement_from_mujoco(model: 'mujoco.MjModel | None' = None) -> pin.SE3:
    """Placement of the thermos tip in the link7 (joint 7) frame, read from the MuJoCo scene."""
    import mujoco

    if model is None:
        model = scene_mod.build_model()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    link7 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, 'link7')
    tip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, scene_mod.THERMOS_TIP_SITE)
    o_link7 = pin.SE3(data.xmat[link7].reshape(3, 3).copy(), data.xpos[link7].copy())
    o_tip = pin.SE3(data.site_xmat[tip].reshape(3, 3).copy(), data.site_xpos[tip].copy())
    return o_link7.actInv(o_tip)


def tool_placement_from_mjcf() -> pin.SE3:
    """Placement of the thermos tip in the link7 (joint 7) frame from the MJCF files alone:
    the arm's flange site (iiwa14.xml) times the tool's ``tip`` site (thermos.xml), both read
    by pinocchio."""
    arm = pin.buildModelFromMJCF(str(scene_mod.ROBOT_XML))
    tool = pin.buildModelFromMJCF(str(scene_mod.TOOL_XML))
    for model, name, path in ((arm, scene_mod.FLANGE_SITE, scene_mod.ROBOT_XML),
                              (tool, 'tip', scene_mod.TOOL_XML)):
        if not model.existFrame(name):
            raise ValueError(f'{path} has no site {name!r}')
    flange = arm.frames[arm.getFrameId(scene_mod.FLANGE_SITE)]
    if flange.parentJoint != arm.getJointId('joint7'):
        raise ValueError(f'{scene_mod.FLANGE_SITE} of {scene_mod.ROBOT_XML} is not on joint7')
    return flange.placement * tool.frames[tool.getFrameId('tip')].placement


def build_pinocchio_model(tool_placement: pin.SE3 | None = None) -> pin.Model:
    """The arm from iiwa14.xml with velocity limits set and a ``thermos_tip`` frame on joint 7
    (at `tool_placement` in link7, default :func:`tool_placement_from_mjcf`)."""
    model = pin.buildModelFromMJCF(str(scene_mod.ROBOT_XML))
    if model.nq != 7:
        raise ValueError(f'{scene_mod.ROBOT_XML} gave a pinocchio model with nq={model.nq}, '
                         'expected 7')
    model.velocityLimit = VELOCITY_LIMITS.copy()
    if tool_placement is None:
        tool_placement = tool_placement_from_mjcf()
    joint7 = model.getJointId('joint7')
    parent_frame = model.getFrameId('link7')
    model.addFrame(pin.Frame(TOOL_FRAME, joint7, parent_frame, tool_placement,
                             pin.FrameType.OP_FRAME))
    return model


def wrist_offset(flange_or_link7: pin.SE3) -> np.ndarray:
    """The wrist centre relative to the shoulder centre for a link7 pose (m)."""
    return flange_or_link7.act(WRIST_IN_LINK7) - SHOULDER


def wrist_distance(flange_or_link7: pin.SE3) -> float:
    """Distance shoulder centre to wrist centre for a link7 pose (m)."""
    return float(np.linalg.norm(wrist_offset(flange_or_link7)))


def reach_limits(margin: float = 0.01) -> tuple[float, float]:
    """Range of shoulder-to-wrist distances the arm can realise (m), shrunk by `margin`.

    The longest is the straight elbow (0.82 m); the shortest is the elbow bent to its 120 deg
    limit: sqrt(0.42^2 + 0.40^2 - 2 * 0.42 * 0.40 * cos(60 deg)) = 0.41 m.
    """
    q4_max = 2.0944
    shortest = np.sqrt(UPPER_ARM ** 2 + FOREARM ** 2 + 2 * UPPER_ARM * FOREARM * np.cos(q4_max))
    return float(shortest + margin), float(UPPER_ARM + FOREARM - margin)
