"""Benchmark of one SCT engine step (map, project, distances, FSM, reward, observation).

    python bench/bench_engine.py [--steps N] [--seed S] [--check]

Runs episodes of the pouring template with the sct-shaped reward, a kinematic robot (the pose
after a step is the target) and a policy that mixes a scripted approach with random actions,
so every state (Translational, Tilt, Pour) is timed.  Prints the median time of one
``SctEngine.step`` in microseconds (goal: under 100 us, DESIGN.md section 7), then a breakdown per
state and for the 'none' template with the 'shaped' reward.  --check exits with 1 when the
median misses the goal.
"""
import argparse
import pathlib
import sys
import time

import numpy as np

try:
    import sct_core  # noqa: F401  (sourced tools/env.sh: the built workspace)
except ImportError:  # not sourced tools/env.sh: the library is ROS-free, use the source tree
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
                           / 'sct_core'))

from sct_core import Scene, SctEngine, load_template, pose  # noqa: E402

GOAL_US = 100.0
MUG = (0.6, 0.1, 0.1)


def episodes(engine, n_steps, rng, n_inputs):
    """Yield (state name, seconds) for n_steps steps over as many episodes as needed."""
    sc = Scene({'mug_tip': pose(MUG)})
    hover = np.array(MUG) + (-0.02, 0.0, 0.04)
    done = 0
    while done < n_steps:
        H = pose((rng.uniform(0.3, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(0.25, 0.45)))
        engine.reset(H, sc)
        for _ in range(80):
            if rng.random() < 0.3:
                a = rng.uniform(-1.0, 1.0, n_inputs)
            else:
                a = np.zeros(n_inputs)
                a[:3] = np.clip((hover - H.translation) / 0.025, -1, 1)
                if engine.state == 'pour':
                    a[:3] = (0.0, 1.0, 0.0)
            a = tuple(float(x) for x in a)
            state = engine.state
            t0 = time.perf_counter()
            r = engine.step(H, a, sc)
            dt = time.perf_counter() - t0
            yield state, dt
            H = r.target
            done += 1
            if done >= n_steps:
                return


def measure(template_name, condition, n_steps, seed):
    template = load_template(template_name)
    engine = SctEngine(template, condition)
    rng = np.random.default_rng(seed)
    for _ in episodes(engine, 2000, rng, template.n_inputs):   # warm-up
        pass
    by_state = {}
    all_us = []
    for state, dt in episodes(engine, n_steps, rng, template.n_inputs):
        us = dt * 1e6
        all_us.append(us)
        by_state.setdefault(state, []).append(us)
    return np.array(all_us), {k: np.array(v) for k, v in by_state.items()}


def row(label, us):
    return (f'  {label:28s} median {np.median(us):7.1f} us   p90 {np.percentile(us, 90):7.1f} us'
            f'   p99 {np.percentile(us, 99):7.1f} us   ({len(us)} steps)')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=20000)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--check', action='store_true', help='exit 1 if the median misses the goal')
    args = parser.parse_args(argv)
    all_us, by_state = measure('pouring', 'sct-shaped', args.steps, args.seed)
    median = float(np.median(all_us))
    print(f'engine step median: {median:.1f} us (goal < {GOAL_US:.0f} us: '
          f'{"met" if median < GOAL_US else "MISSED"})')
    print('pouring template, sct-shaped reward:')
    print(row('all states', all_us))
    for state in ('translational', 'tilt', 'pour'):
        if state in by_state:
            print(row(state, by_state[state]))
    none_us, _ = measure('none', 'shaped', args.steps // 4, args.seed)
    print('none template, shaped reward:')
    print(row('free', none_us))
    return 1 if args.check and median >= GOAL_US else 0


if __name__ == '__main__':
    sys.exit(main())
