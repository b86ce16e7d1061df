"""The Gymnasium environment in process (SctGymEnv over InProcessBackend) and scripted
trajectories through the SCT engine."""
import warnings

import numpy as np
import pinocchio as pin
import pytest
from stable_baselines3.common.env_checker import check_env

from sct_sim.controller import ControllerParams
from sct_sim.env import SctGymEnv
from sct_sim.scripted import SctPourScript
from sct_sim.pouring import SimParams


@pytest.mark.parametrize('condition, n_inputs, template', [
    ('sct-shaped', 3, 'pouring'), ('sct-sparse', 3, 'pouring'),
    ('shaped', 6, 'none'), ('sparse', 6, 'none')])
def test_passes_the_stable_baselines3_env_checker(condition, n_inputs, template):
    env = SctGymEnv.in_process(condition, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        check_env(env, warn=True)
    assert [str(w.message) for w in caught] == []
    assert env.action_space.shape == (n_inputs,)
    assert env.backend.engine.template.name == template
    obs, info = env.reset(seed=1)
    assert obs.shape == (6,) and obs.dtype == np.float32
    assert info['state'] == env.backend.engine.template.initial_state


def test_observation_is_the_thermos_tip_in_the_mug_tip_frame():
    env = SctGymEnv.in_process('sct-shaped')
    obs, _ = env.reset(seed=4)
    tool, mug = env.backend.sim.observation().tool_pose, env.backend.sim.observation().scene['mug_tip']
    rel = mug.actInv(tool)
    assert obs[:3] == pytest.approx(rel.translation, abs=1e-6)
    assert obs[3:] == pytest.approx(pin.log3(rel.rotation), abs=1e-6)


def test_same_seed_and_actions_give_identical_transitions():
    actions = np.random.default_rng(7).uniform(-1, 1, size=(25, 3))
    runs = []
    for _ in range(2):
        env = SctGymEnv.in_process('sct-shaped')
        trace = [env.reset(seed=21)[0]]
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            trace.append((obs, reward, terminated, truncated))
            if terminated or truncated:
                break
        runs.append(trace)
    assert np.array_equal(runs[0][0], runs[1][0])
    for (o1, r1, te1, tr1), (o2, r2, te2, tr2) in zip(runs[0][1:], runs[1][1:]):
        assert np.array_equal(o1, o2) and r1 == r2 and (te1, tr1) == (te2, tr2)


def test_the_step_limit_truncates_without_terminating():
    env = SctGymEnv.in_process('sct-sparse', sim_params=SimParams(max_steps=4))
    env.reset(seed=2)
    flags = [env.step(np.zeros(3))[2:4] for _ in range(4)]
    assert flags[:3] == [(False, False)] * 3
    assert flags[3] == (False, True)


def test_an_episode_whose_scene_was_drawn_again_says_so_in_its_summary():
    # Starts up to 1 m beside the mug: the far part of the box is beyond the arm's reach.
    params = SimParams(max_steps=2, start_offset_low=(-0.05, 0.3, 0.2),
                       start_offset_high=(0.05, 1.0, 0.25))
    env = SctGymEnv.in_process('sct-sparse', sim_params=params)
    redraws = {}
    for seed in range(6):
        env.reset(seed=seed)
        drawn = env.backend.sim.scene_redraws
        info = {}
        for _ in range(2):
            info = env.step(np.zeros(3))[4]
        summary = info['sct_episode']
        assert summary.get('scene_redraws', 0) == drawn
        assert ('scene_redraws' in summary) == (drawn > 0)
        redraws[seed] = drawn
    assert any(redraws.values()) and not all(redraws.values()), redraws


def sct_pour(env, seed, tilt=0.5, z=0.0):
    """A scripted policy through the SCT: head for the template's pour ring on the side the
    thermos comes from, then tilt towards the mug at half the template's tilt rate."""
    P = env.backend.engine.template.parameters
    script = SctPourScript((0.0, P['pour_offset'], P['pour_height']), tilt, z,
                           P['step_translation'])
    obs, info = env.reset(seed=seed)
    states = {info['state']}
    for _ in range(150):
        obs, reward, terminated, truncated, info = env.step(script(obs, info['state']))
        states.add(info['state'])
        if terminated or truncated:
            return info, reward, terminated, truncated, states
    raise AssertionError('the scripted pour did not end the episode')


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_a_careful_approach_and_pour_through_the_sct_succeeds(seed):
    env = SctGymEnv.in_process('sct-shaped')
    info, reward, terminated, truncated, states = sct_pour(env, seed)
    assert info['outcome'] == 'success', info['detail']
    assert terminated and not truncated
    assert states == {'translational', 'tilt', 'pour'}
    assert info['reward_terms']['terminal'] == 20.0          # Eq. 11: +20 on success


def tilt_early(env, seed, steps=25):
    """Turn the thermos towards -y where it starts, far from the mug (6-D twist for the
    template 'none'; the same intent as translation actions for the SCT, which keeps upright)."""
    env.reset(seed=seed)
    info = {}
    for _ in range(steps):
        a = np.zeros(env.action_space.shape)
        if a.size == 6:
            a[3] = 1.0                      # rotate about world x: opening towards -y
        else:
            a[:] = (0.0, -0.2, 0.0)         # the SCT maps inputs to translation only here
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    return info


def test_tilting_early_spills_without_the_sct_and_cannot_with_it():
    info = tilt_early(SctGymEnv.in_process('shaped'), seed=5)
    assert info['outcome'] == 'spill', info['detail']
    info = tilt_early(SctGymEnv.in_process('sct-shaped'), seed=5)
    assert info['outcome'] == 'none' and info['ball_places'] == ('thermos', 'thermos')


def test_a_spill_can_leave_the_episode_running_to_its_step_limit():
    """SimParams.spill_ends_episode False: the spill of tilt_early is reported when the
    episode ends at its step limit, which cuts it short (truncated) rather than ending it."""
    env = SctGymEnv.in_process('shaped', sim_params={'spill_ends_episode': False,
                                                     'max_steps': 40})
    env.reset(seed=5)
    a = np.zeros(6)
    a[3] = 1.0
    steps = []
    while True:
        _, _, terminated, truncated, info = env.step(a if len(steps) < 25 else np.zeros(6))
        steps.append((terminated, truncated, info['outcome']))
        if terminated or truncated:
            break
    assert len(steps) == 40, steps
    assert all(s == (False, False, 'none') for s in steps[:-1])
    assert steps[-1] == (False, True, 'spill'), info['detail']
    assert 'outside' in info['ball_places']
    assert 'step limit 40 reached' in info['detail'] and 'ball' in info['detail']
    assert info['reward_terms']['terminal'] == 0.0            # Eq. 9: nothing for a spill
    assert info['sct_episode']['spill'] and not info['sct_episode']['collision']
    # Driven down into the table after the spill: the episode ends there, a collision and a
    # spill both.
    env.reset(seed=5)
    for step in range(40):
        a = np.zeros(6)
        a[3 if step < 25 else 2] = 1.0 if step < 25 else -1.0
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    assert (info['outcome'], terminated) == ('collision', True), info['detail']
    assert info['sct_episode']['spill'] and info['sct_episode']['collision']
    with pytest.raises(ValueError, match="spill_ends_episode must be true or false, got 'no'"):
        SctGymEnv.in_process('shaped', sim_params={'spill_ends_episode': 'no'})


def drive_down(env, seed, steps=20):
    env.reset(seed=seed)
    acted = set()
    info = {}
    for _ in range(steps):
        a = np.zeros(env.action_space.shape)
        a[2] = -1.0
        _, _, terminated, truncated, info = env.step(a)
        acted.update(info['constraints_acted'])
        if terminated or truncated:
            break
    return info, acted


def test_driving_into_the_table_collides_without_the_sct_and_is_prevented_with_it():
    info, _ = drive_down(SctGymEnv.in_process('shaped'), seed=6)
    assert info['outcome'] == 'collision' and 'table' in info['detail']
    env = SctGymEnv.in_process('sct-shaped')
    info, acted = drive_down(env, seed=6)
    assert info['outcome'] == 'none', info['detail']
    assert 'above_table' in acted
    # The thermos came down to the table and stopped above it.
    bottom = env.backend.sim.observation().tool_pose.translation[2] - 0.15
    assert 0.0 < bottom < 0.05


def press_the_wrist_down(env, seed=3):
    """The learned RL-Shaped motion of bench/README.md's "Fig. 5": down and towards the mug,
    the wrist leading, until the episode ends."""
    env.reset(seed=seed)
    a = np.array([-0.4, -0.2, -0.75, 0.0, -0.15, 0.3], dtype=np.float32)
    while True:
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return info


def test_the_baselines_explore_without_the_arm_guard_so_the_wrist_collides_instead_of_resting():
    # A mapping of SimParams fields keeps the condition's unguarded arm.
    info = press_the_wrist_down(SctGymEnv.in_process('shaped', sim_params={'max_steps': 40}))
    assert info['outcome'] == 'collision' and info['detail'] == 'link5 touched table'
    # With the clearance filter the wrist stops 10 mm above the table and rests there, held,
    # without an event, until the step limit.
    info = press_the_wrist_down(SctGymEnv.in_process('shaped', sim_params=SimParams(max_steps=40)))
    assert info['outcome'] == 'timeout' and info['clearance_action'] == 'held'
    assert SctGymEnv.in_process('sct-sparse').backend.sim.clearance is not None


def push_out_of_reach(env, steps=40, seed=3):
    """Up and away from the robot, past the arm's reach after about 15 steps; returns the tool
    positions after each step and the last step's info."""
    env.reset(seed=seed)
    a = np.array([0.0, 1.0, 0.6, 0.0, 0.0, 0.0], dtype=np.float32)
    positions = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(a)
        positions.append(env.backend.sim.observation().tool_pose.translation.copy())
        assert not (terminated or truncated)
    return np.array(positions), info


def test_the_baselines_twist_slides_along_the_edge_of_the_reach_instead_of_stopping():
    # The baselines' controller goes to the nearest reachable pose: the push goes on along
    # the edge of the workspace, the tool rising and swinging round the shoulder.
    positions, info = push_out_of_reach(SctGymEnv.in_process('shaped'))
    assert not info['target_rejected'] and 'moved to the nearest reachable pose' in info['detail']
    assert np.linalg.norm(positions[-1] - positions[19]) > 0.1
    # Refusing such targets, as the SCT conditions' controller does, the arm stands still.
    positions, info = push_out_of_reach(SctGymEnv.in_process(
        'shaped', sim_params={'controller': ControllerParams()}))
    assert info['target_rejected'] and info['detail'].startswith('target out of reach')
    assert np.linalg.norm(positions[-1] - positions[19]) < 1e-3


def _site(sim, sid):
    return pin.SE3(sim.data.site_xmat[sid].reshape(3, 3).copy(), sim.data.site_xpos[sid].copy())


def test_the_twist_can_turn_about_the_flange_that_holds_the_thermos():
    # The 'none' template's flange pivot (its comment's value) is the sim's flange in the tip
    # frame; a pure angular input then turns the thermos about it: the flange stays put and
    # the tip swings.
    flange_in_tip = [-0.1, 0.0, -0.075]
    env = SctGymEnv.in_process('shaped', seed=0,
                               template_parameters={'pivot': flange_in_tip})
    env.reset(seed=0)
    sim = env.backend.sim
    tip, flange = _site(sim, sim.index.thermos_tip), _site(sim, sim.index.flange)
    assert tip.actInv(flange.translation) == pytest.approx(flange_in_tip, abs=1e-9)
    for _ in range(5):
        env.step(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0], dtype=np.float32))
    tip2, flange2 = _site(sim, sim.index.thermos_tip), _site(sim, sim.index.flange)
    assert np.linalg.norm(flange2.translation - flange.translation) < 0.004
    assert np.linalg.norm(tip2.translation - tip.translation) > 0.03


def test_a_widened_mug_needs_the_templates_radii_around_it():
    """The pouring template's radii around the mug are set for the 70 mm mug; with the mug
    widened 1.5x its mug_radius (0.055 m) lies inside the wall (outer radius 0.0615 m), which
    would let the template steer the thermos into the mug: refused, naming the parameter."""
    with pytest.raises(ValueError, match=r'mug_radius=0\.055 .*0\.0615'):
        SctGymEnv.in_process('sct-shaped', sim_params={'mug_scale': 1.5})
    fitted = {'mug_radius': 0.0745, 'pour_offset': 0.05,      # bench/results/fig5-sct-*-mug1.5-ln
              'pour_band_min': 0.04, 'pour_band_max': 0.06}
    env = SctGymEnv.in_process('sct-shaped', sim_params={'mug_scale': 1.5},
                               template_parameters=fitted)
    env.reset(seed=0)
    with pytest.raises(ValueError, match='tip_keepout_radius=0.04 '):
        SctGymEnv.in_process('sct-shaped', template_parameters={'tip_keepout_radius': 0.04,
                                                                'mug_radius': 0.055})
    SctGymEnv.in_process('shaped', sim_params={'mug_scale': 1.5})   # the twist has no mug radii
