"""The clearance filter in the controller and the simulation: real MuJoCo physics."""
import dataclasses
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from sct_sim import robot, scene
from sct_sim.controller import CartesianController
from sct_sim.env import SctGymEnv
from sct_sim.pouring import PouringSim, SimParams
from sct_sim.safety_filter import HELD, SHORTENED

#: The thermos tilted 80 degrees, opening towards -y and 10 degrees up (the balls stay in),
#: well beside the mug: low enough, the wrist (link 5 / 6, 63 mm around the flange axis)
#: reaches the table while the thermos is still above it.
LYING = pin.exp3(np.array([math.radians(80.0), 0.0, 0.0]))


def lying(z):
    return pin.SE3(LYING, np.array([0.6, 0.25, z]))


def robot_table_gap(sim):
    """Smallest MuJoCo distance between an arm or tool geom and the table top (m)."""
    m, ix = sim.model, sim.index
    return min(mujoco.mj_geomDistance(m, sim.data, int(g), int(ix.table_geoms[0]), 0.2, None)
               for g in ix.robot_geoms)


def lower_the_wrist(sim, seed=3):
    """Carry the thermos over to the lying pose at 12 cm, then lower it 1 cm per step to 4 cm."""
    sim.reset(seed)
    history = []
    targets = [lying(0.12)] * 15 + [lying(z) for z in np.arange(0.11, 0.035, -0.01)] + \
        [lying(0.04)] * 5
    for target in targets:
        obs = sim.step(target)
        history.append((obs, robot_table_gap(sim)))
        if obs.done:
            break
    return history


def test_without_the_filter_the_wrist_hits_the_table():
    history = lower_the_wrist(PouringSim(SimParams(clearance=None, max_steps=0)))
    obs = history[-1][0]
    assert obs.events.collision and 'touched table' in obs.detail
    assert obs.detail.split()[0] in ('link5', 'link6'), obs.detail


def test_the_filter_holds_the_wrist_off_the_table_and_says_so():
    sim = PouringSim(SimParams(max_steps=0))
    history = lower_the_wrist(sim)
    assert not any(o.events.collision for o, _ in history), history[-1][0].detail
    acted = [o for o, _ in history if o.clearance.active]
    assert acted, 'the filter never acted'
    assert {o.clearance.action for o in acted} <= {SHORTENED, HELD}
    assert HELD in {o.clearance.action for o in acted}
    assert {o.clearance.link for o in acted} <= {'link5', 'link6'}
    assert all(o.clearance.obstacle == 'table' for o in acted)
    assert all(o.clearance.describe() in o.detail for o in acted)
    # Commanded clearance 5 mm; the measured arm tracks it to about a millimetre.
    gaps = [gap for _, gap in history]
    assert min(gaps) > 0.003, min(gaps)
    held = history[-1][0]
    margin = SimParams().clearance.margin
    assert held.clearance.action == HELD and margin <= held.clearance.distance < margin + 0.001
    # The target asked for 4 cm; the arm stopped where the wrist is 5 mm above the table.
    assert held.tool_pose.translation[2] > 0.065
    # Moving up again is never blocked.
    for _ in range(8):
        obs = sim.step(lying(0.15))
    assert obs.tool_pose.translation[2] > 0.14 and not obs.clearance.active


def test_episodes_with_the_filter_acting_are_deterministic():
    a = lower_the_wrist(PouringSim(SimParams(max_steps=0)), seed=4)
    b = lower_the_wrist(PouringSim(SimParams(max_steps=0)), seed=4)
    assert len(a) == len(b)
    for (oa, ga), (ob, gb) in zip(a, b):
        assert np.array_equal(oa.q, ob.q) and ga == gb and oa.clearance == ob.clearance


def test_the_environment_reports_the_filter():
    env = SctGymEnv.in_process('sct-shaped', seed=0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(3))
    assert info['clearance_action'] == 'clear' and info['clearance_detail'] == ''


def test_translation_and_rotation_of_the_reference_arrive_together():
    model = robot.build_pinocchio_model()
    ix = scene.SceneIndex(scene.build_model())
    ctl = CartesianController(model, ix.kp, ix.kv, ix.ctrl_range)
    q0, err = ctl.solve(pin.SE3(np.eye(3), np.array([0.72, 0.3, 0.3])), robot.READY)
    ctl.reset(q0)
    start = ctl.reference
    # 1 rad at 2 rad/s takes 50 ticks; the 1 cm translation is spread over the same 50.
    target = pin.SE3(pin.exp3(np.array([1.0, 0.0, 0.0])),
                     start.translation + np.array([0.0, 0.01, 0.0]))
    ctl.set_target(target, duration=0.1)
    for tick in range(1, 51):
        ctl.tick(ctl.q_ref)
        moved = np.linalg.norm(ctl.reference.translation - start.translation) / 0.01
        turned = np.linalg.norm(pin.log3(start.rotation.T @ ctl.reference.rotation)) / 1.0
        assert moved == pytest.approx(tick / 50) and turned == pytest.approx(tick / 50)
    assert ctl.reference.isApprox(target)


def test_the_filter_must_share_the_controllers_model():
    from sct_sim.safety_filter import ClearanceFilter

    model = robot.build_pinocchio_model()
    ix = scene.SceneIndex(scene.build_model())
    other = ClearanceFilter.for_iiwa14(robot.build_pinocchio_model())
    with pytest.raises(ValueError, match='kinematic model'):
        CartesianController(model, ix.kp, ix.kv, ix.ctrl_range, clearance=other)
    assert dataclasses.is_dataclass(SimParams().clearance)
