"""Uniformly random actions through the pouring SCT in the simulation never collide.

DESIGN.md's safety target: zero collisions in >= 20,000 random-action steps through the SCT.
The SCT keeps the thermos off the table and the mug; the robot side's clearance filter
(sct_sim.safety_filter, in the sim's controller) keeps the arm and the thermos's mount off
them.  Random actions push the thermos down next to and over the mug and swing the wrist over
the rim, which is where the arm used to touch them.
"""
import multiprocessing
import os
import signal

import numpy as np
import pytest

from sct_sim.env import SctGymEnv

SEEDS = (0, 1, 2, 3)
STEPS_PER_SEED = 5000


def run_seed(seed, steps):
    env = SctGymEnv.in_process('sct-shaped', seed=seed)
    actions = np.random.default_rng(10_000 + seed)
    episodes, taken, acted, collisions = 0, 0, 0, []
    while taken < steps:
        env.reset()
        episodes += 1
        done = False
        while not done and taken < steps:
            _, _, terminated, truncated, info = env.step(actions.uniform(-1.0, 1.0, 3))
            taken += 1
            done = terminated or truncated
            acted += info['clearance_action'] in ('shortened', 'held')
            if info['outcome'] == 'collision':
                sim = env.backend.sim
                tip = sim.mug_tip_pose().actInv(sim.tool_pose())
                collisions.append(
                    f'seed {seed} episode {episodes} step {info["step"]} ({info["state"]}, '
                    f'from {info["previous_state"]}): {info["detail"]}; thermos tip in the mug '
                    f'tip frame {np.round(tip.translation, 3).tolist()} m, tilt '
                    f'{np.degrees(np.arccos(np.clip(tip.rotation[2, 2], -1, 1))):.1f} deg, '
                    f'constraints {info.get("constraints_acted")}')
    return episodes, taken, acted, collisions


# 20,000 simulated steps take minutes even on an idle 2-core machine (the seeds run in
# parallel, one process per core); the suite's 300 s per test leaves no room for a machine
# busy with other work.
@pytest.mark.timeout(900)
def test_random_actions_through_the_sct_never_collide():
    episodes = steps = acted = 0
    collisions = []
    # Forked workers: the function lives in this test module, which spawned workers could not
    # import; they only step the in-process sim (no ROS, no torch).  A fork inherits the
    # SIGTERM handler that rclpy installed in this process for earlier tests, which keeps a
    # worker alive through the pool's terminate: the workers take the default back, and the
    # pool is closed and joined, so they end on their own once the work is done.
    workers = min(len(SEEDS), os.cpu_count() or 1)
    with multiprocessing.get_context('fork').Pool(
            workers, initializer=signal.signal, initargs=(signal.SIGTERM, signal.SIG_DFL)) as pool:
        results = pool.starmap(run_seed, [(seed, STEPS_PER_SEED) for seed in SEEDS])
        pool.close()
        pool.join()
    for e, s, a, c in results:
        episodes, steps, acted, collisions = episodes + e, steps + s, acted + a, collisions + c
    assert steps >= 20_000
    # The actions do bring the arm to the obstacles: the filter had to act.
    assert acted > 0
    assert not collisions, (f'{len(collisions)} collisions in {episodes} episodes, {steps} '
                            'steps:\n' + '\n'.join(collisions))


def test_the_same_seed_gives_the_same_random_episodes():
    assert run_seed(7, 300) == run_seed(7, 300)
