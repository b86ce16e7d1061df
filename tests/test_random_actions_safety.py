"""Uniformly random actions through the pouring SCT in the simulation never collide.

The short form of tools/random_safety.py (`make bench-safety` runs DESIGN.md's >= 20,000
steps): the SCT keeps the thermos off the table and the mug, the robot side's clearance filter
(sct_sim.safety_filter) the arm and the thermos's mount, and random actions push both towards
them.
"""
import pytest

from random_safety import run_seed, sweep

SEEDS = (0, 1, 2, 3)
STEPS_PER_SEED = 1500


# Minutes on a busy 2-core machine (the seeds run in parallel, one process per core).
@pytest.mark.timeout(600)
def test_random_actions_through_the_sct_never_collide():
    episodes, steps, acted, collisions = sweep(SEEDS, STEPS_PER_SEED)
    assert steps == len(SEEDS) * STEPS_PER_SEED
    # The actions do bring the arm to the obstacles: the filter had to act.
    assert acted > 0
    assert not collisions, (f'{len(collisions)} collisions in {episodes} episodes, {steps} '
                            'steps:\n' + '\n'.join(collisions))


def test_the_same_seed_gives_the_same_random_episodes():
    assert run_seed(7, 300) == run_seed(7, 300)
