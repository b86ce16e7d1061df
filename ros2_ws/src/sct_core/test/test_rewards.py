"""Each reward equation against values computed by hand from the paper's formulas."""
import math

import numpy as np
import pinocchio as pin
import pytest

from sct_core import SctEngine, Events, Outcome, Scene, load_template, make_reward, pose
from sct_core.rewards import (ShapedParams, action_cost, sct_step_reward, shaped_terms)

DEG = math.pi / 180.0
POURING = load_template('pouring')
# The pour point on the mug axis, for the hand-computed cases of the distance term.
POURING_AXIS = load_template('pouring', parameters={'pour_offset': 0.0})
#: Height of the pour ring over the base with the mug tip at z = 0.1, as in these tests.
RING_Z = 0.1 + POURING.parameters['pour_height']


# ------------------------------------------------------------------ Eq. 5 and Eq. 10-11

def test_eq10_by_hand():
    # 20 (0.30 - 0.28) - (0.25 + 0.25 + 0.04) = 0.4 - 0.54
    assert sct_step_reward(0.30, 0.28, (0.5, -0.5, 0.2)) == pytest.approx(-0.14)


def test_eq5_with_k_and_diagonal_r():
    # 10 * 0.02 - (2 * 0.25 + 1 * 0.25 + 0.5 * 0.04) = 0.2 - 0.77
    assert sct_step_reward(0.30, 0.28, (0.5, -0.5, 0.2), k=10.0,
                           weights=(2.0, 1.0, 0.5)) == pytest.approx(-0.57)
    assert action_cost((1.0, 2.0), (0.5, 0.25)) == pytest.approx(1.5)
    with pytest.raises(ValueError):
        action_cost((1.0, 2.0), (1.0,))


def terms(reward, *, d_prev=0.3, d_now=0.28, a=(0.5, -0.5, 0.2), changed=False,
          outcome=Outcome.NONE):
    values = reward.terms(a, d_prev, d_now, changed, outcome, None, None, None)
    return dict(zip(reward.names, values))


def test_sct_shaped_terms_and_eq11_terminals():
    r = make_reward('sct-shaped')
    t = terms(r)
    assert t == pytest.approx({'distance': 0.4, 'action_cost': -0.54, 'terminal': 0.0})
    assert terms(r, outcome=Outcome.SUCCESS)['terminal'] == 20.0
    assert terms(r, outcome=Outcome.COLLISION)['terminal'] == -20.0
    assert terms(r, outcome=Outcome.TIMEOUT)['terminal'] == 0.0
    # a spill costs as much as a collision (a deviation from Eq. 11); spill 0 is the paper's
    assert terms(r, outcome=Outcome.SPILL)['terminal'] == -20.0
    paper = make_reward('sct-shaped', {'spill': 0.0})
    assert terms(paper, outcome=Outcome.SPILL)['terminal'] == 0.0
    for condition in ('sct-sparse', 'sparse'):
        assert make_reward(condition).params.value(Outcome.SPILL) == -20.0
    shaped = make_reward('shaped').params
    assert shaped.value(Outcome.SPILL) == 0.0     # Eq. 9: spilling costs through Eq. 8
    assert shaped.value(Outcome.SUCCESS) == 200.0
    # Table I's collision penalty, at Eq. 11's value; collision 0 gives Eq. 9 as printed
    assert shaped.value(Outcome.COLLISION) == -20.0
    assert make_reward('shaped', {'collision': 0.0}).params.value(Outcome.COLLISION) == 0.0


def test_sct_shaped_overrides():
    r = make_reward('sct-shaped', {'k': 10.0, 'action_weights': [2.0, 1.0, 0.5],
                                   'spill': -5.0})
    t = terms(r, outcome=Outcome.SPILL)
    assert t == pytest.approx({'distance': 0.2, 'action_cost': -0.77, 'terminal': -5.0})
    with pytest.raises(ValueError, match="'kk' is not one of sct-shaped"):
        make_reward('sct-shaped', {'kk': 1.0})
    with pytest.raises(ValueError, match="expected a value like 20.0, got 'x'"):
        make_reward('sct-shaped', {'k': 'x'})
    with pytest.raises(ValueError, match='condition must be one of'):
        make_reward('shaped_sct')


def test_sct_sparse_is_eq10_without_the_shaping_term():
    # R = 0.01 I (see the module doc: with R = I standing still is optimal under gamma 0.95)
    r = make_reward('sct-sparse')
    assert r.names == ('action_cost', 'terminal')
    assert terms(r) == pytest.approx({'action_cost': -0.0054, 'terminal': 0.0})
    assert terms(r, outcome=Outcome.SUCCESS)['terminal'] == 20.0
    assert terms(r, outcome=Outcome.COLLISION)['terminal'] == -20.0
    paper = make_reward('sct-sparse', {'action_weights': [1.0, 1.0, 1.0]})
    assert terms(paper) == pytest.approx({'action_cost': -0.54, 'terminal': 0.0})
    # A whole episode at full input costs less than a success pays.
    assert 150 * make_reward('sct-sparse').params.action_weights[0] * 3 < 20.0


def test_sparse_is_terminal_only():
    r = make_reward('sparse')
    assert r.names == ('terminal',)
    assert terms(r) == {'terminal': 0.0}
    assert terms(r, outcome=Outcome.SUCCESS) == {'terminal': 20.0}
    assert terms(r, outcome=Outcome.COLLISION) == {'terminal': -20.0}


# ------------------------------------------------------------------ Eq. 6-9

def test_eq6_to_8_far_from_the_mug():
    # j 0.10 -> 0.08 (> 0.065): r_dist = 15 * 0.02 = 0.3
    # d(rpy) = (0.05, -0.1, 0.05): r_tilt = -0.2;  r = 0.3 - 0.2 / 4 = 0.25
    dist, bonus, tilt = shaped_terms(0.10, 0.08, (0.1, 0.2, -0.1), (0.15, 0.1, -0.05))
    assert (dist, bonus, tilt) == pytest.approx((0.3, 0.0, -0.05))
    assert dist + bonus + tilt == pytest.approx(0.25)


def test_the_tilt_phase_pays_tilting_towards_the_mug_up_to_its_cap():
    p = ShapedParams(tilt_distance=0.2)
    cap = math.radians(p.tilt_cap_deg)
    # j 0.10 (between 0.065 and 0.20): roll 0.1 -> 0.15 paid 20x, the others charged
    dist, bonus, tilt = shaped_terms(0.10, 0.10, (0.1, 0.2, -0.1), (0.15, 0.1, -0.05), p)
    assert (dist, bonus, tilt) == pytest.approx((0.0, 0.0, (20 * 0.05 - 0.1 - 0.05) / 4))
    # tilting away from the mug costs as much as tilting towards it pays
    assert shaped_terms(0.1, 0.1, (0.15, 0, 0), (0.1, 0, 0), p)[2] == pytest.approx(
        -20 * 0.05 / 4)
    # beyond the cap (where the balls would roll out far from the mug) only charged
    assert shaped_terms(0.1, 0.1, (cap, 0, 0), (cap + 0.1, 0, 0), p)[2] == pytest.approx(
        -0.1 / 4)
    # a step across the cap: the part below paid, the part above charged
    assert shaped_terms(0.1, 0.1, (cap - 0.05, 0, 0), (cap + 0.05, 0, 0), p)[2] == \
        pytest.approx((20 * 0.05 - 0.05) / 4)
    # from 0.20 m in (the pouring template's tilt_distance); beyond, the far branch
    assert shaped_terms(0.2, 0.2, (0, 0, 0), (0.1, 0, 0), p)[2] == pytest.approx(20 * 0.1 / 4)
    assert shaped_terms(0.2, 0.201, (0, 0, 0), (0.1, 0, 0), p)[2] == pytest.approx(-0.1 / 4)
    # near the mug the pouring branch pays on past the cap
    assert shaped_terms(0.05, 0.05, (cap, 0, 0), (cap + 0.1, 0, 0), p)[2] == pytest.approx(
        20 * 0.1 / 4)
    # off by default: Eq. 8 as printed charges the same tilt at j = 0.10
    assert shaped_terms(0.1, 0.1, (0.1, 0, 0), (0.15, 0, 0))[2] == pytest.approx(-0.05 / 4)


def test_eq6_to_8_near_the_mug():
    # j 0.05 -> 0.03 (<= 0.065): r_dist = 0.3 + 0.2; r_tilt = 20 * 0.05 - 0.1 - 0.05 = 0.85
    dist, bonus, tilt = shaped_terms(0.05, 0.03, (0.1, 0.2, -0.1), (0.15, 0.1, -0.05))
    assert (dist, bonus, tilt) == pytest.approx((0.3, 0.2, 0.2125))
    # the threshold itself is the pouring branch ("otherwise" of j_t > near_distance)
    assert shaped_terms(0.07, 0.065, (0, 0, 0), (0, 0, 0))[1] == 0.2
    assert shaped_terms(0.07, 0.066, (0, 0, 0), (0, 0, 0))[1] == 0.0
    # the paper's 0.04 m on request: j = 0.05 is then the far branch
    paper = ShapedParams(near_distance=0.04)
    assert shaped_terms(0.06, 0.05, (0, 0, 0), (0.05, 0, 0), paper) == pytest.approx(
        (0.15, 0.0, -0.05 / 4))
    assert shaped_terms(0.05, 0.04, (0, 0, 0), (0, 0, 0), paper)[1] == 0.2


def test_euler_angle_changes_wrap():
    # roll 3.1 -> -3.1 is a change of +0.083 rad, not -6.2
    _, _, tilt = shaped_terms(0.1, 0.1, (3.1, 0.0, 0.0), (-3.1, 0.0, 0.0))
    assert tilt == pytest.approx(-(2 * math.pi - 6.2) / 4)


def test_pour_axis_parameter():
    p = ShapedParams(pour_axis='-y')
    _, _, tilt = shaped_terms(0.03, 0.03, (0.0, 0.0, 0.0), (0.05, -0.1, 0.0), p)
    assert tilt == pytest.approx((-0.05 + 20 * 0.1) / 4)


def test_shaped_reward_from_poses_uses_rpy_in_the_mug_tip_frame():
    mug = pose((0.6, 0.1, 0.1), rpy=(0.0, 0.0, 0.7))     # the mug frame is yawed
    sc = Scene({'mug_tip': mug})
    prev = mug * pose((0.0, 0.0, 0.05), rpy=(0.1, 0.2, -0.1))
    now = mug * pose((0.0, 0.0, 0.03), rpy=(0.15, 0.1, -0.05))
    r = make_reward('shaped')
    t = dict(zip(r.names, r.terms((0.0,) * 6, None, None, False, Outcome.SUCCESS, prev, now, sc)))
    assert t == pytest.approx({'distance': 0.3, 'near_bonus': 0.2, 'tilt': 0.2125,
                               'terminal': 200.0})
    t = dict(zip(r.names, r.terms((0.0,) * 6, None, None, False, Outcome.COLLISION, prev, now,
                                  sc)))
    assert t['terminal'] == -20.0


def test_shaped_target_offset_measures_j_to_a_point_over_the_rim_in_the_mug_frame():
    mug = pose((0.6, 0.1, 0.1), rpy=(0.0, 0.0, 0.7))
    sc = Scene({'mug_tip': mug})
    # 12 cm and then 5 cm over the rim centre, upright: j 0.065 -> 0.005 to a point 5.5 cm up.
    prev, now = mug * pose((0.0, 0.0, 0.12)), mug * pose((0.0, 0.0, 0.05))
    r = make_reward('shaped', {'target_offset': [0.0, 0.0, 0.055], 'near_distance': 0.04})
    t = dict(zip(r.names, r.terms((0.0,) * 6, None, None, False, Outcome.NONE, prev, now, sc)))
    assert t == pytest.approx({'distance': 15 * 0.06, 'near_bonus': 0.2, 'tilt': 0.0,
                               'terminal': 0.0})
    # The offset is in the mug tip frame: sideways along the yawed mug's x, j stays 0.
    off = make_reward('shaped', {'target_offset': [0.03, 0.0, 0.0]})
    side = mug * pose((0.03, 0.0, 0.0))
    t = dict(zip(off.names, off.terms((0.0,) * 6, None, None, False, Outcome.NONE, side, side,
                                      sc)))
    assert t['distance'] == 0.0 and t['near_bonus'] == 0.2
    # The default measures to the mug tip itself (Eq. 7): 0.12 -> 0.05, not in the 0.04 ball.
    t = dict(zip(r.names, make_reward('shaped', {'near_distance': 0.04}).terms(
        (0.0,) * 6, None, None, False, Outcome.NONE, prev, now, sc)))
    assert t['distance'] == pytest.approx(15 * 0.07) and t['near_bonus'] == 0.0
    with pytest.raises(ValueError, match='target_offset'):
        make_reward('shaped', {'target_offset': [0.0, 0.055]})
    with pytest.raises(ValueError, match='target_offset'):
        make_reward('shaped', {'target_offset': [0.0, 0.0, float('nan')]})


# ------------------------------------------------------------------ the distance term at a
# state change: measured with the function of the state the step ended in

def tilt_pose(xy, z, tilt_deg, mug=(0.6, 0.1, 0.1)):
    """Tool at (xy, z), tilted by tilt_deg towards the mug."""
    h = np.array(mug[:2]) - np.array(xy)
    h = h / np.linalg.norm(h)
    k = np.array([-h[1], h[0], 0.0])
    return pose((xy[0], xy[1], z), rotation=pin.exp3(k * tilt_deg * DEG))


def test_distance_term_at_tilt_to_pour_is_remeasured_with_the_pour_function():
    sc = Scene({'mug_tip': pose((0.6, 0.1, 0.1))})
    e = SctEngine(POURING_AXIS, 'sct-shaped')
    prev = tilt_pose((0.6, 0.04), RING_Z + 0.005, 40.0)   # 0.06 from the pour ring: Tilt
    e.reset(prev, sc, state='tilt')
    e.plan((0.0, 0.0, 0.0), prev, sc)
    now = tilt_pose((0.6, 0.08), RING_Z, 45.0)     # 0.02 from the pour ring: Pour
    r = e.evaluate(now, sc)
    assert (r.previous_state, r.state, r.transitioned) == ('tilt', 'pour', True)
    # d_{t-1} and d_t both as remaining tilt: (135 - 40) - (135 - 45) = 5 deg
    assert r.reward_terms['distance'] == pytest.approx(20 * 5 * DEG)
    assert r.transition_distance == pytest.approx(90 * DEG)
    # (mixing the functions would have given 20 * (0.064 - 1.571) = -30)


def test_distance_term_at_a_state_change_can_be_zeroed():
    sc = Scene({'mug_tip': pose((0.6, 0.1, 0.1))})
    e = SctEngine(POURING_AXIS, make_reward('sct-shaped', {'on_state_change': 'zero'}))
    prev = tilt_pose((0.6, 0.04), RING_Z + 0.005, 40.0)
    e.reset(prev, sc, state='tilt')
    e.plan((0.0, 0.0, 0.0), prev, sc)
    now = tilt_pose((0.6, 0.08), RING_Z, 45.0)
    r = e.evaluate(now, sc)
    assert r.state == 'pour' and r.reward_terms['distance'] == 0.0
    # the next step, within Pour, is a normal progress term (from the measured pose)
    e.plan((0.0, 0.0, 0.0), now, sc)
    r = e.evaluate(tilt_pose((0.6, 0.08), RING_Z, 50.0), sc)
    assert r.reward_terms['distance'] == pytest.approx(20 * 5 * DEG)


def test_distance_term_at_translational_to_tilt_and_back():
    sc = Scene({'mug_tip': pose((0.6, 0.1, 0.1))})
    e = SctEngine(POURING, 'sct-shaped')
    a = pose((0.6, -0.11, 0.1))                  # d = 0.21
    e.reset(a, sc)
    e.plan((0.0, 1.0, 0.0), a, sc)
    b = pose((0.6, -0.09, 0.1))                  # d = 0.19: Tilt
    r = e.evaluate(b, sc)
    assert r.state == 'tilt'
    # remeasured with Tilt's function, the distance to the pour ring (0.04 from the mug axis,
    # 0.07 above the mug tip), for both poses
    ring = POURING.parameters['pour_offset'], POURING.parameters['pour_height']
    d_a, d_b = (math.hypot(0.1 - y - ring[0], ring[1]) for y in (-0.11, -0.09))
    assert r.reward_terms['distance'] == pytest.approx(20 * (d_a - d_b))
    e.plan((0.0, -1.0, 0.0), b, sc)
    r = e.evaluate(pose((0.6, -0.13, 0.1)), sc)    # d = 0.23 > 0.22: back, moved away
    assert (r.previous_state, r.state) == ('tilt', 'translational')
    assert r.reward_terms['distance'] == pytest.approx(-20 * 0.04)


def test_engine_total_is_the_sum_of_terms_and_uses_the_applied_action():
    sc = Scene({'mug_tip': pose((0.6, 0.1, 0.1))})
    e = SctEngine(POURING, 'sct-shaped', action_scale=0.5)
    H = pose((0.3, 0.1, 0.3))
    e.reset(H, sc)
    r = e.step(H, (1.0, 0.0, 0.0), sc, events=Events(success=True))
    assert r.reward_terms['action_cost'] == pytest.approx(-1.0)   # the policy's action
    assert r.reward_terms['distance'] == pytest.approx(20 * 0.0125 * 0.3 /
                                                       math.hypot(0.3, 0.2), rel=0.05)
    assert r.reward == pytest.approx(sum(r.reward_terms.values()))
    assert r.reward_terms['terminal'] == 20.0 and r.outcome == 'success'
