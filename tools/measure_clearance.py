"""Uniformly random actions through the pouring SCT: collisions, closest approach of each arm
link to the table and the mug, what the clearance filter did, and its cost per tick.

    python tools/measure_clearance.py --seeds 0 1 2 3 4 5 --episodes 24
    python tools/measure_clearance.py --seeds 0 1 2 3 4 5 --episodes 24 --no-filter
    python tools/measure_clearance.py --cost-steps 3000

Distances are MuJoCo's (mj_geomDistance between the arm's and tool's collision geoms and the
table's and mug's), of the measured state after every RL step.  Actions: numpy's default_rng
(1000 + seed), uniform in [-1, 1]^3; the scene: SctGymEnv.in_process('sct-shaped', seed=seed).
"""
import argparse
import collections
import time

import mujoco
import numpy as np

from sct_sim.env import SctGymEnv
from sct_sim.pouring import SimParams


def episodes(seeds, count, with_filter):
    closest = collections.defaultdict(list)
    acted = collections.Counter()
    collisions, steps = [], 0
    for seed in seeds:
        env = SctGymEnv.in_process('sct-shaped', seed=seed,
                         sim_params=None if with_filter else SimParams(clearance=None))
        sim = env.backend.sim
        m, d, ix = sim.model, sim.data, sim.index
        robot = [(int(g), mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g]))
                 for g in ix.robot_geoms]
        obstacles = [(int(g), 'table') for g in ix.table_geoms] + \
            [(int(g), 'mug') for g in ix.mug_geoms]
        actions = np.random.default_rng(1000 + seed)
        for episode in range(count):
            env.reset()
            best, done, info = {}, False, {}
            while not done:
                _, _, terminated, truncated, info = env.step(actions.uniform(-1.0, 1.0, 3))
                steps += 1
                done = terminated or truncated
                report = sim.observation().clearance
                if report.active:
                    acted[(report.action, report.link, report.obstacle)] += 1
                for g, link in robot:
                    for h, obstacle in obstacles:
                        distance = mujoco.mj_geomDistance(m, d, g, h, 0.1, None)
                        if distance < best.get((link, obstacle), 0.1):
                            best[(link, obstacle)] = distance
            for key, value in best.items():
                closest[key].append(value)
            if info.get('outcome') == 'collision':
                collisions.append((seed, episode, info['step'], info['state'], info['detail']))
    return steps, collisions, closest, acted


def cost(steps, seed=3):
    env = SctGymEnv.in_process('sct-shaped', seed=seed)
    clearance = env.backend.sim.controller.clearance
    filter_call = clearance.filter
    times = []

    def timed(q_ref, q_new):
        start = time.perf_counter()
        out = filter_call(q_ref, q_new)
        times.append(time.perf_counter() - start)
        return out

    clearance.filter = timed
    actions = np.random.default_rng(seed)
    taken = 0
    while taken < steps:
        env.reset()
        done = False
        while not done and taken < steps:
            _, _, terminated, truncated, _ = env.step(actions.uniform(-1.0, 1.0, 3))
            taken += 1
            done = terminated or truncated
    return np.array(times) * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seeds', type=int, nargs='*', default=[0, 1, 2, 3, 4, 5])
    parser.add_argument('--episodes', type=int, default=24, help='episodes per seed')
    parser.add_argument('--no-filter', action='store_true', help='SimParams(clearance=None)')
    parser.add_argument('--cost-steps', type=int, default=0,
                        help='only time the filter over this many random steps')
    args = parser.parse_args()
    if args.cost_steps:
        t = cost(args.cost_steps)
        print(f'clearance filter per tick over {len(t)} ticks: median {np.median(t):.1f} us, '
              f'mean {t.mean():.1f} us, p90 {np.percentile(t, 90):.1f} us, '
              f'p99 {np.percentile(t, 99):.1f} us')
        return
    start = time.perf_counter()
    steps, collisions, closest, acted = episodes(args.seeds, args.episodes, not args.no_filter)
    n = len(args.seeds) * args.episodes
    print(f'filter {"off" if args.no_filter else "on"}: {len(collisions)} collisions in {n} '
          f'episodes, {steps} steps ({time.perf_counter() - start:.0f} s)')
    for c in collisions:
        print('  seed {} episode {} step {} ({}): {}'.format(*c))
    print('closest approach (link, obstacle): episodes within 10 cm, median and minimum of '
          'the episode minima (mm)')
    for (link, obstacle), values in sorted(closest.items(), key=lambda kv: min(kv[1])):
        v = np.array(values) * 1000
        print(f'  {link:>14} {obstacle:>5}: {len(v):4d}  median {np.median(v):6.1f}  '
              f'min {v.min():6.1f}')
    if acted:
        print('steps the filter acted in (action, link, obstacle):')
        for key, count in acted.most_common():
            print(f'  {key}: {count}')


if __name__ == '__main__':
    main()
