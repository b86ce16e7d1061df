"""The Cartesian controller on the real MuJoCo arm: tracking, refusals, limits, gravity."""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from sct_sim import robot, scene
from sct_sim.controller import CartesianController, ControllerParams

START = pin.SE3(np.eye(3), np.array([0.72, 0.3, 0.3]))


class Arm:
    """The scene with the balls parked on the floor, driven tick by tick by the controller."""

    def __init__(self, model=None, params=None):
        self.model = model if model is not None else scene.build_model()
        self.data = mujoco.MjData(self.model)
        self.ix = scene.SceneIndex(self.model)
        kin = robot.build_pinocchio_model(robot.tool_placement_from_mujoco(self.model))
        self.ctl = CartesianController(kin, self.ix.kp, self.ix.kv, self.ix.ctrl_range, params)
        q0, err = self.ctl.solve(START, robot.READY)
        assert err < 1e-9
        for adr, pos in zip(self.ix.ball_qpos, ([1.5, 1.5, -0.73], [1.5, -1.5, -0.73])):
            self.data.qpos[adr:adr + 3] = pos
        self.data.qpos[self.ix.arm_qpos] = q0
        self.data.ctrl[self.ix.arm_actuators] = q0
        mujoco.mj_forward(self.model, self.data)
        self.ctl.reset(q0)
        self.max_speed_ratio = 0.0
        self.q_min = np.full(7, np.inf)
        self.q_max = np.full(7, -np.inf)

    @property
    def q(self):
        return self.data.qpos[self.ix.arm_qpos].copy()

    def tool(self):
        return self.ctl.forward(self.q)

    def run(self, ticks):
        d, ix = self.data, self.ix
        for _ in range(ticks):
            d.ctrl[ix.arm_actuators] = self.ctl.tick(d.qpos[ix.arm_qpos])
            mujoco.mj_step(self.model, d, nstep=10)
            q, dq = d.qpos[ix.arm_qpos], d.qvel[ix.arm_qvel]
            self.max_speed_ratio = max(self.max_speed_ratio,
                                       float(np.max(np.abs(dq) / robot.VELOCITY_LIMITS)))
            self.q_min = np.minimum(self.q_min, q)
            self.q_max = np.maximum(self.q_max, q)
            assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.ctrl))


def pose_error(a, b):
    e = a.actInv(b)
    return float(np.linalg.norm(e.translation)), float(np.linalg.norm(pin.log3(e.rotation)))


def test_tracks_reachable_targets_within_a_tenth_of_a_millimetre():
    """Stated accuracy: after 2 s at a target, position error < 0.1 mm, orientation < 1e-3 rad."""
    arm = Arm()
    rng = np.random.default_rng(0)
    tracked = 0
    for _ in range(10):
        offset = rng.uniform([-0.1, -0.35, -0.05], [0.1, 0.1, 0.15])
        tilt, yaw = np.deg2rad(rng.uniform(-90, 90)), np.deg2rad(rng.uniform(-30, 30))
        rotation = pin.exp3(np.array([tilt, 0.0, 0.0])) @ pin.exp3(np.array([0.0, 0.0, yaw]))
        target = pin.SE3(rotation, START.translation + offset)
        if not arm.ctl.set_target(target).accepted:
            continue
        arm.run(200)
        dp, dr = pose_error(arm.tool(), target)
        assert dp < 1e-4 and dr < 1e-3, (offset, tilt, yaw, dp, dr)
        tracked += 1
    assert tracked >= 8
    assert arm.max_speed_ratio <= 1.0


def test_a_moving_target_is_followed_with_a_small_lag():
    """An RL step of 2.5 cm per 0.1 s (the SCT speed limit) lags by less than 5 mm."""
    arm = Arm()
    target = START
    worst = 0.0
    for _ in range(8):
        target = pin.SE3(target.rotation, target.translation + np.array([0.0, -0.025, 0.0]))
        arm.ctl.set_target(target, duration=0.1)
        arm.run(10)
        worst = max(worst, pose_error(arm.tool(), target)[0])
    assert worst < 5e-3


def test_unreachable_targets_are_refused_and_the_arm_holds():
    arm = Arm()
    arm.run(20)
    before = arm.tool()
    for far in ([2.0, 0.0, 0.5], [0.05, 0.0, 0.4], [0.0, 0.0, 1.5]):
        check = arm.ctl.set_target(pin.SE3(np.eye(3), np.array(far)))
        assert not check.accepted and 'wrist' in check.reason
    arm.run(50)
    assert pose_error(arm.tool(), before)[0] < 1e-4
    assert np.all(np.isfinite(arm.q))


def wrist_distance(ctl, tool_pose):
    return robot.wrist_distance(tool_pose * ctl.tool_in_link7.inverse())


@pytest.mark.parametrize('far,edge', [((1.3, 0.3, 0.3), 1), ((0.05, 0.0, 0.45), 0)])
def test_with_nearest_a_target_past_the_reach_goes_to_the_nearest_pose_inside_it(far, edge):
    arm = Arm(params=ControllerParams(beyond_reach='nearest'))
    arm.run(20)
    ctl = arm.ctl
    target = pin.SE3(arm.tool().rotation, np.array(far))
    assert not ctl.reachable(target).accepted
    check = ctl.set_target(target)
    assert check.accepted and check.reason.endswith('moved to the nearest reachable pose')
    moved = ctl.target
    # At the edge of the shell the target crossed (the outer one, or the inner one around the
    # shoulder), the orientation kept, the wrist moved along the line from the shoulder.
    assert np.isclose(wrist_distance(ctl, moved), ctl.reach[edge], atol=1e-5)
    assert np.allclose(moved.rotation, target.rotation)
    wrist = lambda pose: (pose * ctl.tool_in_link7.inverse()).act(robot.WRIST_IN_LINK7)
    along = np.cross(wrist(target) - robot.SHOULDER, wrist(moved) - robot.SHOULDER)
    assert np.linalg.norm(along) < 1e-9
    start = pose_error(arm.tool(), moved)[0]
    arm.run(300)
    assert pose_error(arm.tool(), moved)[0] < 0.2 * start


def test_targets_beyond_the_joint_limits_are_approached_without_leaving_them():
    """A wrist 0.8 m from the shoulder at 150 degrees from the vertical (inside the reach shell)
    needs joint 2 at 150 degrees, past its 120 degree limit.  With a perfect servo (the measured
    joints equal the commanded ones) the IK goes as far as the limits allow and stops there."""
    arm = Arm()
    ctl = arm.ctl
    lo, hi = ctl.model.lowerPositionLimit, ctl.model.upperPositionLimit
    angle = np.deg2rad(150.0)
    wrist = robot.SHOULDER + 0.8 * np.array([np.sin(angle), 0.0, np.cos(angle)])
    link7 = pin.SE3(np.eye(3), wrist - robot.WRIST_IN_LINK7)
    target = link7 * ctl.tool_in_link7
    assert ctl.set_target(target).accepted
    errors = []
    for _ in range(400):
        ctl.tick(ctl.q_ref)
        assert np.all(ctl.q_ref >= lo) and np.all(ctl.q_ref <= hi)
        assert np.all(np.isfinite(ctl.q_ref))
        errors.append(pose_error(ctl.forward(ctl.q_ref), target)[0])
    assert errors[-1] > 0.05                       # out of the joints' reach ...
    assert errors[-1] < errors[0]                  # ... but approached
    assert abs(errors[-1] - errors[-50]) < 1e-3    # and settled at the limit, not oscillating
    assert np.isclose(abs(ctl.q_ref[1]), hi[1] - ctl.params.joint_margin, atol=1e-6)


def test_fast_long_moves_keep_to_the_joint_velocity_limits():
    arm = Arm(params=ControllerParams(max_linear_speed=2.0, max_angular_speed=6.0))
    for offset, tilt in (((0.0, -0.4, 0.05), 80.0), ((0.1, 0.0, 0.1), -60.0), ((0, 0, 0), 0)):
        target = pin.SE3(pin.exp3(np.array([np.deg2rad(tilt), 0.0, 0.0])),
                         START.translation + np.array(offset))
        assert arm.ctl.set_target(target).accepted
        arm.run(150)
    assert 0.5 < arm.max_speed_ratio <= 1.0   # fast enough to matter, never beyond the limit


def test_an_unknown_beyond_reach_is_refused_naming_it():
    with pytest.raises(ValueError, match="beyond_reach must be one of hold, nearest, got 'slide'"):
        ControllerParams(beyond_reach='slide')


def test_bad_targets_raise_value_error():
    arm = Arm()
    with pytest.raises(ValueError, match='non-finite'):
        arm.ctl.set_target(pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.3])))
    bad = pin.SE3.Identity()
    bad.rotation = np.diag([1.0, 1.0, 2.0])
    bad.translation = START.translation
    with pytest.raises(ValueError, match='rotation'):
        arm.ctl.set_target(bad)


def test_gravity_compensation_holds_the_arm_still():
    arm = Arm()
    start = arm.tool()
    arm.run(200)
    assert pose_error(arm.tool(), start)[0] < 2e-4
    # The same servos without gravity compensation sag by centimetres (facts: 2.3 cm at home).
    model = scene.build_model()
    model.body_gravcomp[:] = 0.0
    weak = Arm(model)
    start = weak.tool()
    weak.run(200)
    assert pose_error(weak.tool(), start)[0] > 5e-3
