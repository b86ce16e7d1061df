"""Uniformly random actions through the pouring SCT in the simulation: count the collisions.

    python tools/random_safety.py                    # or: make bench-safety
    python tools/random_safety.py --seeds 0,1 --steps 2000 --jobs 1

DESIGN.md's safety target: zero collisions in >= 20,000 random-action steps through the SCT
(the default: four seeds of 5,000 steps, one process per core).  The SCT keeps the thermos off
the table and the mug; the robot side's clearance filter (sct_sim.safety_filter, in the sim's
controller) keeps the arm and the thermos's mount off them.  Random actions push the thermos
down next to and over the mug and swing the wrist over the rim, which is where the arm used to
touch them.  Prints the steps, episodes, steps in which the filter acted and every collision
(where the thermos tip was, the template's state and the constraints that acted); exits 1 on
any collision.  tests/test_random_actions_safety.py is the short form in `make test`.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import sys
import time

import numpy as np


def run_seed(seed, steps):
    """(episodes, steps, steps the filter acted in, collision descriptions) of `steps` uniformly
    random actions through sct-shaped, the actions drawn from seed 10,000 + `seed`."""
    from sct_sim.env import SctGymEnv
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
    env.close()
    return episodes, taken, acted, collisions


def sweep(seeds, steps_per_seed, jobs=None):
    """run_seed for every seed, `jobs` processes at a time (default: one per core); returns the
    totals (episodes, steps, steps the filter acted in, collision descriptions)."""
    jobs = max(1, min(len(seeds), jobs or os.cpu_count() or 1))
    # Forked workers step only the in-process sim (no ROS, no torch).  A fork inherits any
    # SIGTERM handler rclpy installed in the parent (a test process that started nodes before),
    # which keeps a worker alive through the pool's terminate: the workers take the default
    # back, and the pool is closed and joined, so they end on their own once the work is done.
    with multiprocessing.get_context('fork').Pool(
            jobs, initializer=signal.signal, initargs=(signal.SIGTERM, signal.SIG_DFL)) as pool:
        results = pool.starmap(run_seed, [(seed, steps_per_seed) for seed in seeds])
        pool.close()
        pool.join()
    episodes = steps = acted = 0
    collisions = []
    for e, s, a, c in results:
        episodes, steps, acted, collisions = episodes + e, steps + s, acted + a, collisions + c
    return episodes, steps, acted, collisions


def _seeds(text):
    try:
        seeds = [int(s) for s in text.split(',') if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'seeds must be comma-separated integers, got {text!r}')
    if not seeds:
        raise argparse.ArgumentTypeError(f'no seed in {text!r}')
    return seeds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seeds', type=_seeds, default=[0, 1, 2, 3],
                    help='comma-separated seeds, one sequence of random actions each')
    ap.add_argument('--steps', type=int, default=5000, help='steps per seed (default 5000)')
    ap.add_argument('--jobs', type=int, default=None, help='processes (default: one per core)')
    args = ap.parse_args(argv)
    if args.steps < 1:
        ap.error(f'--steps must be >= 1, got {args.steps}')
    t0 = time.monotonic()
    episodes, steps, acted, collisions = sweep(args.seeds, args.steps, args.jobs)
    wall = time.monotonic() - t0
    print(f'random actions through the SCT: {steps} steps in {episodes} episodes '
          f'(seeds {",".join(map(str, args.seeds))}), {wall:.1f} s')
    print(f'clearance filter acted in {acted} steps; collisions: {len(collisions)}')
    for c in collisions:
        print('  ' + c)
    return 1 if collisions else 0


if __name__ == '__main__':
    sys.exit(main())
