"""The MJCF scene: it compiles, runs without MuJoCo warnings, and pinocchio reads the same arm."""
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from sct_sim import robot, scene


@pytest.fixture(scope='module')
def model():
    return scene.build_model()


def warnings_of(data):
    return {mujoco.mjtWarning(i).name: data.warning[i].number
            for i in range(len(data.warning)) if data.warning[i].number}


def test_scene_compiles_with_the_published_numbers(model):
    ix = scene.SceneIndex(model)
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    arm_bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in scene.ARM_BODIES]
    assert model.body_mass[arm_bodies].sum() == pytest.approx(30.61)
    assert ix.joint_range[:, 1] == pytest.approx(
        [2.96706, 2.0944, 2.96706, 2.0944, 2.96706, 2.0944, 3.05433])
    assert model.jnt_actfrcrange[model.actuator_trnid[ix.arm_actuators, 0], 1] == pytest.approx(
        robot.TORQUE_LIMITS)
    balls = model.body_mass[ix.ball_bodies]
    assert balls == pytest.approx([0.0027, 0.0027])
    assert model.geom_size[ix.ball_geoms, 0] == pytest.approx([0.02, 0.02])
    assert model.geom_solref[ix.ball_geoms].tolist() == [[-80000.0, -28.0]] * 2
    # Visual geoms never collide; collision geoms sit in group 3.
    visual = (model.geom_contype == 0) & (model.geom_conaffinity == 0)
    assert set(model.geom_group[visual]) <= {2}
    assert set(model.geom_group[~visual]) <= {0, 2, 3}  # the floor plane is drawn and collides
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, 'home') >= 0


def test_one_second_of_random_control_gives_no_warning(model):
    ix = scene.SceneIndex(model)
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, 'home')
    mujoco.mj_resetDataKeyframe(model, data, key)
    rng = np.random.default_rng(0)
    lo, hi = ix.ctrl_range[:, 0], ix.ctrl_range[:, 1]
    for _ in range(20):                       # 20 x 50 ms
        data.ctrl[ix.arm_actuators] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data, nstep=50)
    assert data.time == pytest.approx(1.0)
    assert warnings_of(data) == {}
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_pinocchio_and_mujoco_forward_kinematics_agree(model):
    data = mujoco.MjData(model)
    ix = scene.SceneIndex(model)
    kin = robot.build_pinocchio_model(robot.tool_placement_from_mujoco(model))
    kdata = kin.createData()
    assert kin.nq == 7
    tip = kin.getFrameId(robot.TOOL_FRAME)
    flange = kin.getFrameId(scene.FLANGE_SITE)
    links = [(kin.getFrameId(b), mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b))
             for b in scene.ARM_BODIES[1:]]
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(kin.lowerPositionLimit, kin.upperPositionLimit)
        data.qpos[ix.arm_qpos] = q
        mujoco.mj_kinematics(model, data)
        pin.framesForwardKinematics(kin, kdata, q)
        for frame, site in ((tip, ix.thermos_tip), (flange, ix.flange)):
            worst = max(worst, np.abs(kdata.oMf[frame].translation - data.site_xpos[site]).max())
            assert np.abs(kdata.oMf[frame].rotation
                          - data.site_xmat[site].reshape(3, 3)).max() < 1e-9
        for frame, body in links:
            worst = max(worst, np.abs(kdata.oMf[frame].translation - data.xpos[body]).max())
    assert worst < 1e-9


def test_pinocchio_reads_the_arm_inertias_and_limits(model):
    kin = robot.build_pinocchio_model(robot.tool_placement_from_mujoco(model))
    masses = [kin.inertias[i].mass for i in range(1, 8)]
    assert masses == pytest.approx([5.76, 6.35, 3.5, 3.5, 3.5, 1.8, 1.2])
    assert kin.effortLimit == pytest.approx(robot.TORQUE_LIMITS)
    assert kin.velocityLimit == pytest.approx(robot.VELOCITY_LIMITS)
    assert kin.upperPositionLimit == pytest.approx(
        [2.96706, 2.0944, 2.96706, 2.0944, 2.96706, 2.0944, 3.05433])
    # The home keyframe of iiwa14.xml puts the flange at (0.669, 0, 0.285), tool z (0.707, 0, -0.707).
    data = kin.createData()
    pin.framesForwardKinematics(kin, data, robot.HOME)
    flange = data.oMf[kin.getFrameId(scene.FLANGE_SITE)]
    assert flange.translation == pytest.approx([0.669, 0.0, 0.285], abs=1e-3)
    assert flange.rotation[:, 2] == pytest.approx([0.7071, 0.0, -0.7071], abs=1e-3)


def test_gravity_compensation_matches_the_arm_gravity_torques(model):
    """MuJoCo's gravcomp (through the actuators) equals pinocchio's gravity torques of the arm
    plus the tool, so the servos hold the arm without sagging."""
    data = mujoco.MjData(model)
    ix = scene.SceneIndex(model)
    kin = robot.build_pinocchio_model(robot.tool_placement_from_mujoco(model))
    # Add the tool (gripper and thermos) to link7's inertia for the comparison.
    tool = pin.Inertia.Zero()
    mujoco.mj_kinematics(model, data)
    link7 = pin.SE3(data.xmat[ix.link7].reshape(3, 3).copy(), data.xpos[ix.link7].copy())
    for name in scene.TOOL_BODIES:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        body = pin.SE3(pin.Quaternion(*model.body_iquat[b]).matrix(), model.body_ipos[b].copy())
        world = pin.SE3(data.xmat[b].reshape(3, 3).copy(), data.xpos[b].copy()) * body
        inertia = pin.Inertia(model.body_mass[b], np.zeros(3), np.diag(model.body_inertia[b]))
        tool += link7.actInv(world).act(inertia)
    kin.inertias[7] = kin.inertias[7] + tool
    kdata = kin.createData()
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.uniform(kin.lowerPositionLimit, kin.upperPositionLimit) * 0.8
        data.qpos[ix.arm_qpos] = q
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        expected = pin.computeGeneralizedGravity(kin, kdata, q)
        assert data.qfrc_gravcomp[ix.arm_qvel] == pytest.approx(expected, abs=1e-6)


def mug_ring(model):
    """Radii (m) of the mug's wall boxes about its axis, and their widths along the ring."""
    mug = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, scene.MUG_BODY)
    walls = [g for g in range(model.ngeom) if model.geom_bodyid[g] == mug
             and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and model.geom_contype[g]
             and abs(model.geom_size[g][0] - scene.MUG_WALL_HALF_THICKNESS) < 1e-9]
    return (np.hypot(model.geom_pos[walls, 0], model.geom_pos[walls, 1]),
            2 * model.geom_size[walls, 1])


def test_a_wider_mug_keeps_its_ring_closed_and_moves_bore_handle_and_obstacle_with_it(model):
    spec = scene.build_spec()
    scene.scale_mug(spec, 1.5)
    wide = spec.compile()
    r1, w1 = mug_ring(model)
    r15, w15 = mug_ring(wide)
    assert len(r1) == len(r15) == 20
    assert r1 == pytest.approx(scene.MUG_WALL_RADIUS) and r15 == pytest.approx(0.057)
    # 20 boxes every 18 degrees: each at least as wide as the arc between two neighbours.
    assert np.all(w15 >= 2 * np.pi * 0.057 / 20) and w15 == pytest.approx(1.5 * w1)
    assert scene.mug_shape(1.5).inner_radius == pytest.approx(0.054)
    assert scene.mug_shape(1.0) == scene.MUG_SHAPE
    narrow, widened = scene.scene_obstacles(model), scene.scene_obstacles(wide)
    assert widened.mug_radius == pytest.approx(1.5 * narrow.mug_radius)
    assert widened.mug_handle[0] - narrow.mug_handle[0] == pytest.approx(0.5 * 0.041)
    assert widened.mug_height == narrow.mug_height


def test_mug_scale_widens_the_simulated_mug_and_its_events_and_rejects_bad_values():
    from sct_sim.pouring import PouringSim, SimParams

    sim = PouringSim(SimParams(mug_scale=1.5), np.random.default_rng(0))
    assert mug_ring(sim.model)[0] == pytest.approx(0.057)
    assert sim.monitor.mug.inner_radius == pytest.approx(0.054)
    assert sim.tracer.bore_radius == pytest.approx(0.054)
    for bad in (0.5, float('nan'), 4.0):
        with pytest.raises(ValueError, match='mug_scale'):
            SimParams(mug_scale=bad)


def test_start_tilt_starts_the_thermos_tilted_towards_the_mug_with_the_balls_in_it():
    from sct_core import Outcome
    from sct_sim.pouring import PouringSim, SimParams

    params = SimParams(start_tilt_deg=75.0, start_offset_low=(0.0, 0.07, 0.09),
                       start_offset_high=(0.0, 0.07, 0.09))
    sim = PouringSim(params, np.random.default_rng(0))
    obs = sim.reset(3)
    axis = obs.tool_pose.rotation[:, 2]
    assert np.degrees(np.arccos(axis[2])) == pytest.approx(75.0, abs=1.0)
    assert axis[1] < -0.9   # the opening faces -y, the mug's side of the default start box
    for _ in range(5):
        obs = sim.step()
    assert obs.ball_places == ('thermos', 'thermos') and obs.events.outcome() == Outcome.NONE
    upright = PouringSim(SimParams(), np.random.default_rng(0)).reset(3)
    assert upright.tool_pose.rotation[2, 2] == pytest.approx(1.0, abs=1e-3)
    for bad in (-1.0, 90.0, float('nan')):
        with pytest.raises(ValueError, match='start_tilt_deg'):
            SimParams(start_tilt_deg=bad)


def _rebound_ratio(sim, drop=0.3):
    """Restitution of a ball dropped `drop` m onto the floor: sqrt(rebound height / drop)."""
    m = sim.model
    q = sim.index.ball_qpos[0]
    data = mujoco.MjData(m)
    data.qpos[q + 2] = scene.BALL_RADIUS + drop
    mujoco.mj_forward(m, data)
    heights = []
    for _ in range(1500):   # 1.5 s: the fall, the first bounce and its top
        mujoco.mj_step(m, data)
        heights.append(data.qpos[q + 2])
    heights = np.array(heights)
    first = int(np.argmin(heights[:600]))
    return float(np.sqrt((heights[first:].max() - scene.BALL_RADIUS) / drop))


def test_ball_restitution_sets_how_high_a_dropped_ball_bounces_and_rejects_bad_values():
    from sct_sim.pouring import PouringSim, SimParams

    rng = np.random.default_rng(0)
    assert _rebound_ratio(PouringSim(SimParams(), rng)) == pytest.approx(0.85, abs=0.03)
    for e in (0.3, 0.5):
        sim = PouringSim(SimParams(ball_restitution=e), rng)
        assert _rebound_ratio(sim) == pytest.approx(e, abs=0.05)
        assert sim.model.geom_solref[sim.index.ball_geoms, 0].tolist() == [-80000.0, -80000.0]
    for bad in (0.0, 1.0, -0.2, float('nan')):
        with pytest.raises(ValueError, match='ball_restitution'):
            SimParams(ball_restitution=bad)
