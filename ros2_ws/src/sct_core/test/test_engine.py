"""The engine: FSM walk, constraint property over random episodes, action validation."""
import math
import os

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sct_core import (CLAMPED, OK, REJECTED, Events, Scene, SctEngine, load_template,
                      pose, sanitize_action)

POURING = load_template('pouring')
P = POURING.parameters
MUG = (0.6, 0.1, 0.1)
DEG = math.pi / 180.0


def scene(mug=MUG):
    return Scene({'mug_tip': pose(mug)})


def tilt_deg(H):
    return math.degrees(math.acos(min(1.0, H.rotation[2, 2])))


def seek(H, goal, gain=1.0 / 0.025):
    return tuple(np.clip((np.asarray(goal) - H.translation) * gain, -1.0, 1.0))


def pour_hover(mug=MUG):
    """A point near the pour point (pour_offset towards +y of the mug, pour_height above it),
    reached from the robot's side."""
    return np.array(mug) + (-0.02, P['pour_offset'] - 0.02, P['pour_height'] + 0.002)


def run(engine, H, actions_fn, sc, n):
    states, results = [], []
    for _ in range(n):
        r = engine.step(H, actions_fn(H, engine.state), sc)
        H = r.target
        states.append(r.state)
        results.append(r)
    return H, states, results


def compress(states):
    out = []
    for s in states:
        if not out or out[-1] != s:
            out.append(s)
    return out


def test_scripted_approach_walks_translational_tilt_pour():
    sc = scene()
    e = SctEngine(POURING, 'sct-shaped')
    H = pose((0.35, -0.2, 0.4))
    assert e.reset(H, sc).state == 'translational'
    hover = pour_hover()

    def policy(H, state):
        if state == 'pour':
            d = np.array(MUG[:2]) - H.translation[:2]
            d = d / np.linalg.norm(d)
            return (d[0], d[1], 0.0)       # [a1 a2] along the direction to the mug: tilt
        return seek(H, hover)

    H, states, results = run(e, H, policy, sc, 60)
    assert compress(states) == ['translational', 'tilt', 'pour']
    first_tilt = states.index('tilt')
    first_pour = states.index('pour')
    # transitions at the thresholds, measured on the pose after the step
    assert results[first_tilt].distances['tilt'] < P['tilt_distance'] <= \
        results[first_tilt - 1].distances['tilt']
    assert results[first_pour].distances['pour'] < P['pour_radius']
    assert results[first_pour - 1].distances['pour'] >= P['pour_radius']
    # upright while Translational, tilt grows as the distance shrinks in Tilt
    for r in results[:first_tilt + 1]:
        assert tilt_deg(r.target) < 1e-6
    # (where a lift raises the thermos over the rim the distance, and so the tilt, can dip)
    tilts = [tilt_deg(r.target) for r in results[first_tilt + 1:first_pour + 1]]
    ramp = [r.distances['pour'] for r in results[first_tilt + 1:first_pour + 1]]
    assert tilts[0] < 20.0 and tilts[-1] > 30.0 and ramp[-1] < ramp[0]
    # in Pour the tilt increases to the bound and stops there; the first Pour step brings the
    # tip over the pour point (within pour_axis_radius), then the position does not move
    pour = results[first_pour + 1:]
    assert max(tilt_deg(r.target) for r in pour) == pytest.approx(135.0)
    assert all(tilt_deg(r.target) <= 135.0 + 1e-7 for r in pour)
    rho = np.linalg.norm(pour[0].target.translation[:2] - np.array(MUG[:2]))
    assert P['pour_band_min'] - 1e-9 <= rho <= P['pour_band_max'] + 1e-9
    np.testing.assert_allclose(pour[-1].target.translation[:2],
                               pour[0].target.translation[:2], atol=1e-12)
    # Pour's distance is the remaining tilt: it decreases while tilting, 0 at the bound
    ds = [r.transition_distance for r in pour]
    assert all(b <= a + 1e-12 for a, b in zip(ds, ds[1:])) and ds[-1] == pytest.approx(0.0)
    assert all(r.reward_terms['distance'] >= -1e-9 for r in pour)


def test_moving_away_in_tilt_returns_to_translational():
    sc = scene()
    e = SctEngine(POURING, 'sct-shaped')
    H = pose((0.35, 0.1, 0.3))
    e.reset(H, sc)
    H, states, _ = run(e, H, lambda H, s: seek(H, np.array(MUG) + (-0.08, 0.0, 0.14)), sc, 12)
    assert states[-1] == 'tilt' and tilt_deg(H) > 5.0
    H, states, results = run(e, H, lambda H, s: (-1.0, 0.0, 0.0), sc, 12)
    assert compress(states) == ['tilt', 'translational']
    back = states.index('translational')
    assert results[back].distances['translational'] > P['untilt_distance']
    # hysteresis: between tilt_distance and untilt_distance the state stays Tilt, untilted
    for r in results[:back]:
        assert r.distances['translational'] <= P['untilt_distance']
    assert P['tilt_distance'] < results[back - 1].distances['translational']
    assert tilt_deg(results[back - 1].target) < 1e-6
    assert tilt_deg(H) < 1e-6
    # and it comes back to Tilt when approaching again
    H, states, _ = run(e, H, lambda H, s: seek(H, pour_hover()), sc, 10)
    assert 'tilt' in states


def test_one_transition_per_step_and_initial_state():
    e = SctEngine(POURING)
    sc = scene()
    # measured right at the pour point: still Translational after the reset ...
    y = P['pour_offset'] - 0.01
    H = pose(np.array(MUG) + (0.0, y, P['pour_height']))
    assert e.reset(H, sc).state == 'translational'
    e.plan((0.0, 0.0, 0.0), H, sc)
    r = e.evaluate(H, sc)
    assert (r.previous_state, r.state) == ('translational', 'tilt')   # ... one step at a time
    assert r.distances == {'tilt': pytest.approx(math.hypot(y, P['pour_height']))}
    e.plan((0.0, 0.0, 0.0), H, sc)
    r = e.evaluate(H, sc)
    assert (r.previous_state, r.state) == ('tilt', 'pour')


def test_transition_decided_on_the_measured_pose():
    sc = scene()
    e = SctEngine(POURING)
    H = pose((0.6, -0.09, 0.18))           # d = 0.206, above the table clearance
    e.reset(H, sc)
    cmd = e.plan((0.0, 1.0, 0.0), H, sc)     # the target is at d = 0.183
    r = e.evaluate(H, sc)                    # the robot did not move: still Translational
    assert r.state == 'translational'
    assert cmd.target.translation[1] == pytest.approx(-0.065)


def test_command_effects_report_every_constraint():
    sc = scene()
    e = SctEngine(POURING)
    H = pose((0.4, 0.1, -0.2), rpy=(0.3, 0.0, 0.0))   # below the table and tilted
    e.reset(H, sc)
    cmd = e.plan((0.0, 0.0, 0.0), H, sc)
    # The lift out of the table is further than the step limit, but even the zero action
    # needs it: the constrained target is kept, and the step limit says it could not act.
    assert [x.name for x in cmd.effects] == ['workspace', 'tip_around_mug', 'upright',
                                             'above_table', 'above_mug', 'step_limit']
    acted = {x.name: x for x in cmd.effects if x.acted}
    assert set(acted) == {'above_table', 'upright', 'step_limit'}
    # upright, the thermos bottom is its lowest point: the tip goes to table + clearance + length
    floor = MUG[2] + P['table_offset'] + P['table_clearance'] + P['thermos_length']
    assert acted['above_table'].translation == pytest.approx(floor + 0.2)
    assert acted['upright'].rotation == pytest.approx(0.3)
    assert cmd.constraint_active
    assert cmd.target.translation[2] == pytest.approx(floor)
    np.testing.assert_allclose(cmd.mapped.translation, H.translation)


def test_action_scale_keeps_the_speed_limit():
    sc = scene()
    e = SctEngine(POURING, action_scale=3.0)
    H = pose((0.3, -0.3, 0.4))
    e.reset(H, sc)
    r = e.step(H, (0.2, 0.0, 0.0), sc)
    assert r.target.translation[0] - 0.3 == pytest.approx(0.015)
    r = e.step(r.target, (1.0, 1.0, 0.0), sc)
    assert np.linalg.norm(r.target.translation - r.plan.pose.translation) == \
        pytest.approx(P['max_translation'])


def test_episode_end_and_truncation():
    sc = scene()
    e = SctEngine(POURING, max_steps=3)
    H = pose((0.3, -0.3, 0.4))
    e.reset(H, sc)
    r = e.step(H, (0, 0, 0), sc)
    assert not (r.terminated or r.truncated)
    r = e.step(r.target, (0, 0, 0), sc, events=Events(collision=True))
    assert r.terminated and r.outcome == 'collision'
    assert r.reward_terms['terminal'] == -20.0
    with pytest.raises(ValueError, match='reset'):
        e.step(r.target, (0, 0, 0), sc)
    e.reset(H, sc)
    for _ in range(3):
        r = e.step(H, (0, 0, 0), sc)
    assert r.truncated and not r.terminated and r.outcome == 'timeout'


def test_missing_scene_frame():
    e = SctEngine(POURING)
    with pytest.raises(ValueError, match=r"needs the scene frames \['mug_tip'\]"):
        e.reset(pose(), Scene({'cup': pose()}))


def test_none_template_is_an_unconstrained_velocity():
    e = SctEngine(load_template('none'), 'shaped')
    sc = scene()
    H = pose((0.4, 0.0, -1.0))                 # far below the table: nothing stops it
    e.reset(H, sc)
    r = e.step(H, (0.0, 0.0, -1.0, 1.0, 0.0, 0.0), sc)
    np.testing.assert_allclose(r.target.translation, (0.4, 0.0, -1.025))
    np.testing.assert_allclose(r.target.rotation, pin.rpy.rpyToMatrix(6 * DEG, 0, 0),
                               atol=1e-12)
    assert r.effects == () and not r.constraint_active
    assert list(r.reward_terms) == ['distance', 'near_bonus', 'tilt', 'terminal']


def test_the_twist_about_a_pivot_moves_the_pivot_and_swings_the_tool_origin():
    flange = [-0.1, 0.0, -0.075]
    e = SctEngine(load_template('none', {'pivot': flange}), 'shaped')
    sc = scene()
    H = pose((0.4, 0.0, -1.0))
    e.reset(H, sc)
    r = e.step(H, (0.0, 0.0, -1.0, 1.0, 0.0, 0.0), sc)
    # The pivot moves by the linear part; the tool turns 6 degrees about it, which swings the
    # tip (7.5 cm above the pivot) towards -y.
    c = np.array(flange)
    np.testing.assert_allclose(r.target.act(c) - H.act(c), (0.0, 0.0, -0.025), atol=1e-12)
    np.testing.assert_allclose(r.target.rotation, pin.rpy.rpyToMatrix(6 * DEG, 0, 0),
                               atol=1e-12)
    np.testing.assert_allclose(r.target.translation,
                               (0.4, -0.075 * math.sin(6 * DEG),
                                -1.025 - 0.075 * (1 - math.cos(6 * DEG))), atol=1e-12)


@pytest.mark.parametrize('raw, verdict, expected', [
    ([0.1, -0.2, 1.0], OK, (0.1, -0.2, 1.0)),
    ([1.5, -7.0, 0.3], CLAMPED, (1.0, -1.0, 0.3)),
    ([1e300, 0.0, 0.0], CLAMPED, (1.0, 0.0, 0.0)),
    ([math.nan, 0.0, 0.0], REJECTED, (0.0, 0.0, 0.0)),
    ([0.0, math.inf, 0.0], REJECTED, (0.0, 0.0, 0.0)),
    ([0.0, 0.0], REJECTED, (0.0, 0.0, 0.0)),
    ([], REJECTED, (0.0, 0.0, 0.0)),
    ([0.1] * 6, REJECTED, (0.0, 0.0, 0.0)),
    ('abc', REJECTED, (0.0, 0.0, 0.0)),
    (None, REJECTED, (0.0, 0.0, 0.0)),
])
def test_sanitize_action(raw, verdict, expected):
    a, v, reason = sanitize_action(raw, 3)
    assert v == verdict and a == expected
    assert (reason == '') == (verdict == OK)


# ----------------------------------------------------------------------------- property test

STEPS_PER_EPISODE = 50
# 220 x 50 = 11,000 steps; SCT_PROPERTY_EPISODES=5000 for a longer soak.
EPISODES = int(os.environ.get('SCT_PROPERTY_EPISODES', '220'))
TOL_M = 1e-9
TOL_RAD = 1e-7
checked = {'steps': 0, 'states': set()}

coord = st.floats(-1.0, 1.0, allow_nan=False)
action = st.tuples(*[st.floats(-1.5, 1.5, allow_nan=False)] * 3)
step_kind = st.one_of(
    st.tuples(st.just('random'), action),
    st.tuples(st.just('seek'), action),     # towards a point near the mug, plus noise
    st.tuples(st.just('bad'), st.sampled_from([(math.nan, 0.0, 0.0), (math.inf, 1.0, 0.0),
                                               (0.0, 0.0), (1e9, -1e9, 3.0)])),
)
# Points sampled on the thermos (tip frame: the cylinder from the tip along -z): rims of both
# ends, disc centres and wall lines.  An independent check of the tool-aware constraints.
_TH, _S = np.meshgrid(np.linspace(0, 2 * np.pi, 24, endpoint=False),
                      np.linspace(0.0, P['thermos_length'], 7))
THERMOS_POINTS = np.vstack([
    np.stack([P['thermos_radius'] * np.cos(_TH).ravel(), P['thermos_radius'] * np.sin(_TH).ravel(),
              -_S.ravel()]).T,
    [[0.0, 0.0, 0.0], [0.0, 0.0, -P['thermos_length']]]])


LIMIT = POURING.step_limit


def step_change(H, target):
    """(translation m, rotation rad) from H to target."""
    w = pin.log3(H.rotation.T @ target.rotation)
    return (float(np.linalg.norm(target.translation - H.translation)),
            float(np.linalg.norm(w)))


def test_step_limit_scales_the_action_near_the_mug():
    """In Tilt the tilt grows 5 deg per cm: a full step towards the mug turns the thermos more
    than the limit, so the action is scaled down; the target still meets every constraint."""
    sc = scene()
    e = SctEngine(POURING, 'sct-shaped')
    H = tilt_pose_near_mug()
    e.reset(H, sc, state='tilt')
    for _ in range(5):              # settle on the tilt of that distance, as a kinematic robot
        H = e.step(H, (0.0, 0.0, 0.0), sc).target
    assert step_change(H, e.plan((0.0, 0.0, 0.0), H, sc).target) == pytest.approx((0, 0),
                                                                                  abs=1e-9)
    e.evaluate(H, sc)
    cmd = e.plan((0.0, -1.0, -1.0), H, sc)
    move, turn = step_change(H, cmd.target)
    assert 'step_limit' in cmd.constraints_acted
    assert move <= LIMIT[0] + 1e-9 and turn <= LIMIT[1] + 1e-9
    assert turn > 0.7 * LIMIT[1]                     # scaled as little as needed
    check_target(POURING, 'tilt', cmd.target, sc)
    free = SctEngine(load_template('pouring', {'max_step_rotation_deg': 180.0,
                                               'max_step_translation': 1.0}), 'sct-shaped')
    free.reset(H, sc, state='tilt')
    assert 'step_limit' not in free.plan((0.0, -1.0, -1.0), H, sc).constraints_acted
    free.reset(H, sc, state='tilt')
    assert step_change(H, free.plan((0.0, -1.0, -1.0), H, sc).target)[1] > LIMIT[1]


def tilt_pose_near_mug():
    """Upright 0.15 m from the mug tip on its +y side, where Tilt's ramp is steep."""
    return pose(np.add(MUG, (0.0, 0.12, 0.09)))


def check_target(template, state_name, H, sc):
    """Every active constraint of the state holds for H, and the named safety properties."""
    st_ = template.states[state_name]
    violations = st_.violations(H, sc)
    for name, v in violations.items():
        if name == 'pour_ceiling' and v > TOL_RAD:
            # The ceiling yields to the lifts after it: the tip may be above it only as high
            # as a lift needs, so a little lower a lift is violated.
            lower = pin.SE3(H.rotation, H.translation - (0.0, 0.0, 1e-4))
            assert max(c.violation(lower, sc) for c in st_.constraints
                       if c.primitive.lift) > 0.0, f'{state_name}: above the ceiling by {v}'
            continue
        assert v <= TOL_RAD, f'{state_name}: {name} violated by {v}'
    mug = sc.position('mug_tip')
    pts = THERMOS_POINTS @ H.rotation.T + H.translation            # thermos in the base frame
    table = mug[2] + P['table_offset'] + P['table_clearance']
    assert pts[:, 2].min() >= table - TOL_M, 'thermos below the table clearance'
    over_mug = np.hypot(pts[:, 0] - mug[0], pts[:, 1] - mug[1]) < P['mug_radius']
    assert (pts[over_mug, 2] >= mug[2] + P['mug_clearance'] - TOL_M).all(), 'thermos in the mug'
    x, y, z = H.translation
    if math.hypot(x - mug[0], y - mug[1]) < P['tip_keepout_radius'] - TOL_M:
        assert z >= mug[2] + P['tilted_tip_clearance'] - TOL_M
    lo, hi = P['workspace_min'], P['workspace_max']
    assert all(lo[i] - TOL_M <= H.translation[i] <= hi[i] + TOL_M for i in range(3))
    up_z = H.rotation[2, 2]
    if state_name == 'translational':
        assert up_z >= math.cos(TOL_RAD)                                   # upright
    if state_name == 'pour':
        assert math.acos(min(1.0, up_z)) <= P['pour_tilt_max_deg'] * DEG + TOL_RAD


@settings(max_examples=EPISODES, deadline=None, suppress_health_check=list(HealthCheck))
@given(start=st.tuples(st.floats(0.0, 1.2), st.floats(-0.9, 0.9), st.floats(-0.7, 1.3)),
       rpy=st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
       mug=st.tuples(st.floats(0.4, 0.8), st.floats(-0.4, 0.4), st.floats(-0.1, 0.3)),
       first_state=st.sampled_from(['translational', 'tilt', 'pour']),
       noise=st.floats(0.0, 0.01),
       steps=st.lists(step_kind, min_size=STEPS_PER_EPISODE, max_size=STEPS_PER_EPISODE),
       seed=st.integers(0, 2 ** 32 - 1))
def _random_episodes(start, rpy, mug, first_state, noise, steps, seed):
    rng = np.random.default_rng(seed)
    sc = scene(mug)
    e = SctEngine(POURING, 'sct-shaped')
    H = pose(start, rpy=rpy)
    e.reset(H, sc, state=first_state)
    goal = np.array(mug) + (rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                            rng.uniform(0.0, 0.1))
    for kind, raw in steps:
        if kind == 'seek':
            raw = np.add(seek(H, goal), np.multiply(raw, 0.3))
        a, _, _ = sanitize_action(raw, 3)
        state = e.state
        cmd = e.plan(a, H, sc)
        check_target(POURING, state, cmd.target, sc)
        # the step limit: the target is within it of the measured pose, unless even the zero
        # action's target is not (the pose violated a constraint)
        move, turn = step_change(H, cmd.target)
        if move > LIMIT[0] + 1e-9 or turn > LIMIT[1] + 1e-9:
            zero = SctEngine(POURING, 'sct-shaped')
            zero.reset(H, sc, state=state)
            held = zero.plan((0.0, 0.0, 0.0), H, sc).target
            assert step_change(H, held) == pytest.approx((move, turn), abs=1e-9)
        checked['steps'] += 1
        checked['states'].add(state)
        # the robot reaches the target up to a tracking error (position and orientation)
        err = pin.exp6(pin.Motion(rng.normal(0.0, noise, 6)))
        H = cmd.target * err
        r = e.evaluate(H, sc)
        assert r.previous_state == state
        assert math.isfinite(r.reward)


def test_every_target_satisfies_the_active_constraints():
    checked['steps'] = 0
    _random_episodes()
    assert checked['steps'] >= 10_000
    assert checked['states'] == {'translational', 'tilt', 'pour'}


def test_agreed_interface_for_the_other_packages():
    """The names and fields sct_sim and sct_learner code against."""
    from sct_core.engine import Events as E, SctEngine as Eng, default_template_for
    from sct_core.loader import load_template as load
    assert default_template_for('sct-shaped') == default_template_for('sct-sparse') == 'pouring'
    assert default_template_for('shaped') == default_template_for('sparse') == 'none'
    ev = E(success=False, spill=True, collision=False, timeout=False)
    assert ev.spill and not ev.success
    e = Eng(load('pouring'), 'sct-shaped')
    assert (e.n_inputs, e.observation_size, e.template.name) == (3, 6, 'pouring')
    assert Eng(load('none'), 'shaped', action_scale=None).n_inputs == 6
    sc = {'mug_tip': pose(MUG)}               # a plain mapping works as a scene
    H = pose((0.3, -0.2, 0.35))
    first = e.reset(H, sc)
    assert e.state == first.state == first.previous_state == 'translational'
    assert first.reward == 0.0 and first.outcome == 'none'
    assert not (first.terminated or first.truncated)
    assert first.observation.dtype == np.float32 and first.observation.shape == (6,)
    assert first.transition_distance == pytest.approx(math.dist(H.translation, MUG))
    assert set(first.reward_terms) == {'distance', 'action_cost', 'terminal'}
    with pytest.raises(ValueError, match='value 1 is nan'):
        e.plan((0.0, math.nan, 0.0), H, sc)
    with pytest.raises(ValueError, match='2 values, the template takes 3'):
        e.plan((0.0, 0.0), H, sc)
    plan = e.plan((1.5, 0.0, -0.2), H, sc)
    assert plan.clamped and plan.action == (1.0, 0.0, -0.2)
    assert isinstance(plan.target, pin.SE3) and isinstance(plan.constraints_acted, tuple)
    ev = e.evaluate(plan.target, sc, E(collision=True))
    assert (ev.state, ev.previous_state, ev.outcome, ev.terminated) == \
        ('translational', 'translational', 'collision', True)
    assert ev.observation.dtype == np.float32
    assert ev.reward == pytest.approx(sum(ev.reward_terms.values()))
    e.reset(H, sc)
    r = e.step(H, (0.0, 0.0, 0.0), sc, events=E(timeout=True))
    assert r.truncated and not r.terminated and r.outcome == 'timeout'
    # A spill reported with the step limit (the robot let the spilled episode run on): the
    # spill is the outcome, the limit cut the episode short; a spill alone ends it.
    for events, ended in ((E(spill=True, timeout=True), (False, True)),
                          (E(spill=True), (True, False))):
        e.reset(H, sc)
        r = e.step(H, (0.0, 0.0, 0.0), sc, events=events)
        assert (r.outcome, (r.terminated, r.truncated)) == ('spill', ended), events
