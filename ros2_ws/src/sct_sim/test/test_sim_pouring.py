"""PouringSim episodes: randomisation, events from scripted trajectories (no SCT), determinism."""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from sct_sim.pouring import PouringSim, SimParams
from sct_sim.scene import MUG_SHAPE, THERMOS_SHAPE
from sct_sim.scripted import SCRIPTS, WaypointScript, run_script


@pytest.fixture(scope='module')
def sim():
    return PouringSim()


def outcome(obs):
    e = obs.events
    return ('collision' if e.collision else 'spill' if e.spill else 'success' if e.success
            else 'timeout' if e.timeout else 'none')


def test_reset_draws_the_scene_from_the_seed_within_the_ranges(sim):
    p = sim.params
    seen = []
    for seed in range(12):
        obs = sim.reset(seed)
        mug = obs.scene['mug_tip'].translation
        assert np.all(np.abs(mug[:2] - p.mug_center) <= np.array(p.mug_range) + 1e-12)
        assert mug[2] == pytest.approx(MUG_SHAPE.height)          # the rim, on the table
        offset = obs.tool_pose.translation - mug
        assert np.all(offset >= np.array(p.start_offset_low) - 2e-3)
        assert np.all(offset <= np.array(p.start_offset_high) + 2e-3)
        # Upright, tip frame parallel to the world frame; both balls in the thermos, at rest.
        assert np.allclose(obs.tool_pose.rotation, np.eye(3), atol=2e-3)
        assert obs.ball_places == ('thermos', 'thermos')
        assert not obs.done and obs.step == 0 and obs.detail == ''
        seen.append(mug[:2].copy())
        again = sim.reset(seed)
        assert np.array_equal(again.scene['mug_tip'].translation, mug)
        assert np.array_equal(again.q, obs.q) and np.array_equal(again.balls, obs.balls)
    assert len({tuple(np.round(m, 6)) for m in seen}) == len(seen)


def test_an_explicit_generator_drives_the_randomisation():
    a = PouringSim(rng=np.random.default_rng(42))
    b = PouringSim(rng=np.random.default_rng(42))
    for _ in range(3):
        oa, ob = a.reset(), b.reset()
        assert np.array_equal(oa.scene['mug_tip'].translation, ob.scene['mug_tip'].translation)
        assert np.array_equal(oa.q, ob.q)


def test_balls_stay_in_the_upright_thermos_moving_at_the_sct_speed_limit(sim):
    """2.5 cm per 0.1 s step in every direction, with sharp reversals, for 6 s."""
    rng = np.random.default_rng(3)
    obs = sim.reset(4)
    home = obs.tool_pose.translation.copy()
    for step in range(60):
        direction = rng.normal(size=3)
        direction *= 0.025 / np.linalg.norm(direction)
        position = obs.tool_pose.translation + direction
        position = home + np.clip(position - home, -0.08, 0.08)   # stay near the start
        obs = sim.step(pin.SE3(np.eye(3), position))
        assert obs.ball_places == ('thermos', 'thermos'), (step, obs.detail)
        assert not obs.done, obs.detail


@pytest.mark.parametrize('seed', [0, 3, 7, 11])
def test_a_careful_approach_and_pour_succeeds(sim, seed):
    obs = run_script(sim, SCRIPTS['pour'](), seed)
    assert outcome(obs) == 'success', obs.detail
    assert obs.ball_places == ('mug', 'mug')
    assert obs.detail == 'both balls in the mug'


def test_tilting_far_from_the_mug_spills(sim):
    obs = run_script(sim, SCRIPTS['tilt-early'](), 5)
    assert outcome(obs) == 'spill', obs.detail
    assert 'outside' in obs.ball_places
    assert obs.step < 30


def test_driving_down_into_the_table_is_a_collision(sim):
    obs = run_script(sim, SCRIPTS['table'](), 6)
    assert outcome(obs) == 'collision'
    assert 'touched table' in obs.detail
    # The episode ended at the touch: the thermos bottom is at the table top.
    bottom = obs.tool_pose.translation[2] - THERMOS_SHAPE.height
    assert abs(bottom) < 0.01


def test_the_step_limit_is_a_timeout_and_the_sim_then_holds():
    sim = PouringSim(SimParams(max_steps=5))
    obs = sim.reset(1)
    for step in range(1, 6):
        obs = sim.step(obs.tool_pose)
        assert obs.step == step
    assert outcome(obs) == 'timeout' and obs.done
    assert 'step limit 5' in obs.detail
    frozen_time, frozen_q = obs.time, obs.q.copy()
    # After the end no physics runs: a far target changes nothing; the step count goes on.
    moved = pin.SE3(obs.tool_pose.rotation, obs.tool_pose.translation + [0.0, 0.0, 0.05])
    after = sim.step(moved)
    assert after.step == 6 and after.time == frozen_time
    assert np.array_equal(after.q, frozen_q) and after.events == obs.events


def test_out_of_reach_targets_are_refused_and_reported(sim):
    obs = sim.reset(2)
    far = pin.SE3(np.eye(3), np.array([1.6, 0.0, 0.3]))
    after = sim.step(far)
    assert after.target_rejected and 'out of reach' in after.detail
    assert np.linalg.norm(after.tool_pose.translation - obs.tool_pose.translation) < 1e-3
    assert not after.done
    with pytest.raises(ValueError, match='non-finite'):
        sim.step(pin.SE3(np.eye(3), np.array([np.inf, 0.0, 0.3])))


def test_same_seed_and_targets_give_identical_observations():
    """Two sims, and one sim reset twice: bit-identical tool poses, joints, balls, events."""
    script = WaypointScript(SCRIPTS['pour']().waypoints, max_rotation_deg=3.0)
    first, second = PouringSim(), PouringSim()
    traces = []
    for sim in (first, second, first):
        trace = []
        run_script(sim, script, seed=9, on_step=lambda o, t=trace: t.append(o))
        traces.append(trace)
    assert len(traces[0]) > 30
    for trace in traces[1:]:
        assert len(trace) == len(traces[0])
        for a, b in zip(traces[0], trace):
            assert np.array_equal(a.tool_pose.homogeneous, b.tool_pose.homogeneous)
            assert np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq)
            assert np.array_equal(a.balls, b.balls)
            assert a.events == b.events and a.detail == b.detail


def test_a_start_out_of_the_arms_reach_is_drawn_again_and_a_box_out_of_reach_is_named():
    # Starts 0.3-1.0 m beside the mug: the far part of the box is beyond the arm's reach.
    params = SimParams(start_offset_low=(-0.05, 0.3, 0.2), start_offset_high=(0.05, 1.0, 0.25))
    sim = PouringSim(params)
    starts = []
    for seed in range(4):
        obs = sim.reset(seed)
        offset = obs.tool_pose.translation - obs.scene['mug_tip'].translation
        assert np.all(offset >= np.array(params.start_offset_low) - 2e-3)
        assert np.all(offset <= np.array(params.start_offset_high) + 2e-3)
        assert np.allclose(obs.tool_pose.translation, sim.start_pose.translation, atol=2e-3)
        starts.append(sim.start_pose.translation.copy())
    assert sim.unreachable_draws > 0
    sim.reset(2)
    assert np.allclose(sim.start_pose.translation, starts[2])         # a seed gives one scene
    far = PouringSim(dataclasses.replace(params, start_offset_low=(-0.05, 1.4, 0.2),
                                         start_offset_high=(0.05, 1.5, 0.25), scene_draws=3))
    with pytest.raises(ValueError, match=r"3 scenes drawn in a row .*start_offset_low "
                                         r"\[-0.05, 1.4, 0.2\]"):
        far.reset(0)
    with pytest.raises(ValueError, match='scene_draws'):
        SimParams(scene_draws=0)


def test_sim_params_reject_bad_values():
    with pytest.raises(ValueError, match='whole number'):
        SimParams(timestep=0.003)
    with pytest.raises(ValueError, match='ticks_per_step'):
        SimParams(ticks_per_step=0)
    with pytest.raises(ValueError, match='start_offset_low'):
        SimParams(start_offset_low=(0.0, 0.4, 0.2), start_offset_high=(0.1, 0.3, 0.3))
    with pytest.raises(ValueError, match='mug_range'):
        dataclasses.replace(SimParams(), mug_range=(-0.1, 0.0))
    with pytest.raises(ValueError, match='before the first reset'):
        PouringSim().step(pin.SE3.Identity())


def test_ball_places_agree_with_the_container_geometry(sim):
    """The per-tick classification (plain Python) against the vectorised geometry helper, for
    balls put at random places around both containers."""
    import mujoco

    from sct_sim.events import IN_MUG, IN_THERMOS, OUTSIDE, inside

    sim.reset(8)
    m, d, ix = sim.model, sim.data, sim.index
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(300):
        centre = d.xpos[ix.thermos_body] if rng.random() < 0.5 else d.xpos[ix.mug_body]
        for adr in ix.ball_qpos:
            d.qpos[adr:adr + 3] = centre + rng.uniform([-0.05, -0.05, -0.02], [0.05, 0.05, 0.2])
        mujoco.mj_kinematics(m, d)
        balls = d.xpos[ix.ball_bodies]
        in_t = inside(THERMOS_SHAPE, d.xpos[ix.thermos_body], d.xmat[ix.thermos_body], balls,
                      sim.monitor.params.floor_tolerance)
        in_m = inside(MUG_SHAPE, d.xpos[ix.mug_body], d.xmat[ix.mug_body], balls,
                      sim.monitor.params.floor_tolerance)
        expected = [IN_THERMOS if t else IN_MUG if mm else OUTSIDE for t, mm in zip(in_t, in_m)]
        assert sim.monitor.places(d) == expected
        seen.update(expected)
    assert seen == {IN_THERMOS, IN_MUG, OUTSIDE}


def test_playback_poses_the_scene_and_follows_recorded_joints():
    """pose_scene / follow_joints (render --bag): the arm exactly where the recording puts
    it, the mug at the recorded tip, the balls in the thermos and moved along."""
    from sct_sim import robot
    sim = PouringSim()
    mug_tip = pin.SE3(np.eye(3), np.array([0.62, 0.04, 0.095]))
    q0 = robot.READY.copy()
    sim.pose_scene(q0, mug_tip)
    assert sim.mug_tip_pose().isApprox(mug_tip, 1e-9)
    balls0 = np.array([sim.data.qpos[a:a + 3] for a in sim.index.ball_qpos])
    q1 = q0 + np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])     # turn the base by 0.1 rad
    sim.follow_joints(q1, 20)
    assert np.array_equal(sim.data.qpos[sim.index.arm_qpos], q1)
    balls1 = np.array([sim.data.qpos[a:a + 3] for a in sim.index.ball_qpos])
    # The balls went round with the thermos: about 0.1 rad about the base axis.
    turned = [np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0]) for a, b in zip(balls0, balls1)]
    assert np.allclose(turned, 0.1, atol=0.02), turned
    with pytest.raises(ValueError, match='joint positions must be 7 finite values'):
        sim.follow_joints(np.full(7, np.nan), 1)
    with pytest.raises(ValueError, match='ticks must be >= 1, got 0'):
        sim.follow_joints(q1, 0)
