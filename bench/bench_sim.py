"""Pouring simulation speed: physics steps per second, RL steps per second in process, and the
real-time factor, with where the time of an RL step goes.

    make bench-sim
    python bench/bench_sim.py --steps 1000

Figures are wall-clock rates of this process; CPU-time rates (process time) are printed next to
them because a busy machine slows the wall clock without changing the work.  One RL step is
``ticks_per_step`` (10) controller ticks of 10 ms, each 10 physics steps of 1 ms.
"""
import argparse
import os
import sys
import time

import numpy as np


def rate(n, fn):
    """(wall rate, CPU rate) of n calls of fn()."""
    w, c = time.perf_counter(), time.process_time()
    fn(n)
    return n / (time.perf_counter() - w), n / max(time.process_time() - c, 1e-9)


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--steps', type=int, default=600, help='RL steps per measurement')
    p.add_argument('--seed', type=int, default=0)
    args = p.parse_args()

    import mujoco
    import pinocchio as pin
    from sct_sim.env import SctGymEnv
    from sct_sim.pouring import PouringSim, SimParams
    from sct_sim.scripted import SCRIPTS

    params = SimParams()
    sim = PouringSim(params)
    print(f'sct_sim benchmark: physics {params.timestep * 1e3:g} ms, control '
          f'{params.control_rate:g} Hz, {params.ticks_per_step} ticks per RL step; '
          f'mujoco {mujoco.__version__}, pinocchio {pin.__version__}, '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')

    # -- physics alone, from a state with both balls resting in the thermos
    sim.reset(args.seed)
    m, d = sim.model, sim.data
    n_phys = args.steps * params.ticks_per_step * params.substeps
    wall, cpu = rate(n_phys, lambda n: mujoco.mj_step(m, d, nstep=n))
    print(f'physics:            {wall:10.0f} steps/s   (CPU time: {cpu:.0f} steps/s, '
          f'{1e6 / cpu:.1f} us per step)')

    # -- PouringSim.step with the scripted careful pour, episode after episode
    script = SCRIPTS['pour']()
    state = {'obs': sim.reset(args.seed), 'episodes': 0}
    script.reset()

    def sim_steps(n):
        for _ in range(n):
            obs = state['obs']
            target = None if obs.done else script(obs)
            if target is None:
                state['episodes'] += 1
                obs = sim.reset(args.seed + state['episodes'])
                script.reset()
                target = script(obs)
            state['obs'] = sim.step(target)

    wall, cpu = rate(args.steps, sim_steps)
    rtf = wall * params.step_duration
    print(f'RL steps (sim):     {wall:10.1f} steps/s   (CPU time: {cpu:.1f} steps/s; scripted '
          f'pours, resets included)')
    print(f'real-time factor:   {rtf:10.1f} x          (CPU time: '
          f'{cpu * params.step_duration:.1f} x)')

    # -- SctGymEnv in process: the SCT engine and the sim, random actions, as a learner would step it
    env = SctGymEnv.in_process('sct-shaped', seed=args.seed)
    env.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)

    def env_steps(n):
        for _ in range(n):
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, 3))
            if terminated or truncated:
                env.reset()

    wall, cpu = rate(args.steps, env_steps)
    print(f'RL steps (env+SCT): {wall:10.1f} steps/s   (CPU time: {cpu:.1f} steps/s; '
          f'SctGymEnv sct-shaped in process, random actions)')

    # -- where an RL step's time goes (CPU time per RL step)
    obs = sim.reset(args.seed)
    ctl, mon = sim.controller, sim.monitor
    ticks = args.steps * params.ticks_per_step
    q = obs.q
    parts = {
        'physics': lambda n: mujoco.mj_step(m, d, nstep=n * params.substeps),
        'controller': lambda n: [ctl.tick(q) for _ in range(n)],
        'events': lambda n: [mon.update(d, 0.01) for _ in range(n)],
    }
    per_step = {}
    for name, fn in parts.items():
        c = time.process_time()
        fn(ticks)
        per_step[name] = (time.process_time() - c) / args.steps * 1e3
    total = sum(per_step.values())
    print('CPU time per RL step: ' + ', '.join(f'{k} {v:.2f} ms' for k, v in per_step.items())
          + f' (sum {total:.2f} ms: at most {1e3 / total:.0f} RL steps/s on one core)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
