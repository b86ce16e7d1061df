"""Graph overhead: SAC training steps per second through the ROS graph vs in process.

Every figure comes from this one invocation on the same machine with the same settings: for
each learner mode the in-process backend (sim + engine library, no DDS) and then, right
after it, the ROS graph in each of its two forms: composed (`train --compose`: sct_engine's
and the sim's nodes hosted by this process, on the learner's executor; their own ROS domain,
ROS_DOMAIN_ID + 1, so they do not meet the other graph) and as processes (sct_engine and sim
as separate processes, started once and idle meanwhile, the learner here talking DDS).
Prints each figure and its ratio to the in-process one (goal: graph / in-process >= 0.9 in
the sequential, bit-identical mode).

    make bench-graph                     # 5000 steps each, learning from step 1000
    python bench/bench_graph.py --steps 1500 --learning-starts 500
    python bench/bench_graph.py --profile runs/bench-graph/profile   # py-spy of each graph

With --profile DIR, py-spy samples the sequential graph runs: composed, this process (learner,
engine and sim) into DIR/composed/; as processes, the learner (this process), sct_engine and
sim into DIR/processes/.  It writes, per process, the collapsed stacks (<proc>.txt) and a
summary (summary.txt: CPU seconds per step, the functions with the most own time, the callers
with the most inclusive time).  Timings under the profiler are slower than without it.
"""
import argparse
import collections
import os
import pathlib
import signal
import subprocess
import sys
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def train_steps(env, steps, learning_starts, seed, mode='sequential'):
    """(steps/s from the first step to the end of learn(), seconds of learn()'s start-up
    before the first step)."""
    import dataclasses
    import torch
    from stable_baselines3 import SAC
    from sct_learner.config import SacConfig
    from sct_learner.training import overlapped_class
    sac = dataclasses.replace(SacConfig(), learning_starts=learning_starts, buffer_size=100_000)
    torch.set_num_threads(sac.torch_threads)
    algorithm = SAC if mode == 'sequential' else overlapped_class(
        dataclasses.replace(sac, overlap=True, learner=mode))
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    class Clock(BaseCallback):
        """Starts the clock after learn()'s first reset: through the graph that reset also
        waits for DDS to discover the new learner node (seconds), a start-up cost, not a
        per-step one."""
        def _on_training_start(self):
            self.t0 = time.perf_counter()

        def _on_step(self):
            return True

    model = algorithm('MlpPolicy', env, seed=seed, verbose=0, **sac.sb3_kwargs('sct-shaped'))
    # No output: SB3's default logger would leave an SB3-<date> folder in the temp directory.
    model.set_logger(Logger(None, []))
    clock = Clock()
    t_call = time.perf_counter()
    model.learn(total_timesteps=steps, callback=clock)
    return steps / (time.perf_counter() - clock.t0), clock.t0 - t_call


class Profiler:
    """py-spy recording a set of processes (label -> pid) until stop()."""

    RATE = 200

    def __init__(self, out: pathlib.Path, pids: dict):
        import shutil
        exe = shutil.which('py-spy')
        if exe is None:
            raise SystemExit('--profile needs py-spy (make setup installs it)')
        out.mkdir(parents=True, exist_ok=True)
        self.out = out
        self.procs = {}
        for label, pid in pids.items():
            self.procs[label] = subprocess.Popen(
                [exe, 'record', '--pid', str(pid), '--rate', str(self.RATE), '--format', 'raw',
                 '--nonblocking', '--output', str(out / f'{label}.txt')],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0)  # py-spy attaches

    def stop(self, steps: int) -> str:
        for proc in self.procs.values():
            proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            proc.wait(30)
        text = '\n'.join(summarize(self.out / f'{label}.txt', label, steps, self.RATE)
                         for label in self.procs)
        (self.out / 'summary.txt').write_text(text)
        return text


def summarize(path: pathlib.Path, label: str, steps: int, rate: int, top: int = 12) -> str:
    """Own and inclusive time per function of py-spy's collapsed stacks, per RL step."""
    if not path.exists():
        return f'== {label}: no profile written'
    own, incl = collections.Counter(), collections.Counter()
    total = 0
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack:
            continue
        n = int(count)
        total += n
        frames = [f.split(' (')[0] + ' (' + f.split(' (')[-1].split('/')[-1]
                  if ' (' in f else f for f in stack.split(';')]
        own[frames[-1]] += n
        for f in set(frames):
            incl[f] += n
    per_step = lambda n: f'{1e6 * n / rate / steps:7.1f} us/step'  # noqa: E731
    lines = [f'== {label}: {total / rate:.1f} s of samples (active threads), '
             f'{per_step(total).strip()} over {steps} steps',
             '  own time:']
    lines += [f'    {per_step(n)}  {f}' for f, n in own.most_common(top)]
    lines.append('  inclusive time:')
    lines += [f'    {per_step(n)}  {f}' for f, n in incl.most_common(top)]
    return '\n'.join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--steps', type=int, default=5000)
    p.add_argument('--learning-starts', type=int, default=1000)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--logs', default='runs/bench-graph/logs', help="folder of the nodes' logs")
    p.add_argument('--profile', default='', metavar='DIR',
                   help='record every process of the sequential graph run with py-spy into DIR')
    p.add_argument('--modes', default=','.join(MODES),
                   help='comma-separated learner modes to measure, of ' + ', '.join(MODES) +
                        ' (sequential SB3; the overlapped split with its learner in a thread '
                        'or a process)')
    p.add_argument('--no-overlap', action='store_true',
                   help='measure only the sequential mode (= --modes sequential)')
    p.add_argument('--graphs', default=','.join(GRAPHS),
                   help='comma-separated forms of the graph to measure, of ' +
                        ', '.join(GRAPHS) + ' (%(default)s)')
    args = p.parse_args()
    if args.steps <= args.learning_starts:
        p.error(f'--steps ({args.steps}) must exceed --learning-starts ({args.learning_starts})')
    modes = ['sequential'] if args.no_overlap else args.modes.split(',')
    graphs = args.graphs.split(',')
    if not graphs or set(graphs) - set(GRAPHS):
        p.error(f'--graphs must name some of {", ".join(GRAPHS)}, got {args.graphs!r}')
    if 'sequential' not in modes or set(modes) - set(MODES):
        p.error(f'--modes must include sequential and name only {", ".join(MODES)}, got '
                f'{args.modes!r}')

    from sct_sim.env import InProcessBackend, SctGymEnv
    import rclpy
    from rclpy.context import Context
    from rclpy.logging import LoggingSeverity
    from sct_learner.bringup import Console, Graph, wait_ready
    from sct_learner.graph import GraphOptions, graph_nodes, ready_conditions
    from sct_learner.graph_backend import GraphBackend
    from sct_learner.hosted import host_robot_side
    # The training graph's engine and sim (lock-step, no recorder); their logs go to files,
    # warnings and errors to this console.  They wait, idle, while the in-process figures are
    # measured: each mode is measured in process and then through the graph, back to back, so
    # that the machine's drift over the minutes of a run stays out of the ratio.
    opts = GraphOptions(run='bench-graph', record=False)
    logs = pathlib.Path(args.logs)
    graph = Graph(sink=Console(logs))
    inproc = {}
    over = {g: {} for g in graphs}
    summaries = []
    composed = None
    try:
        children = []
        if 'processes' in graphs:
            children = [graph.start_node(spec) for spec in graph_nodes(opts)[:-1]]
            wait_ready(graph, *ready_conditions(opts), 60)
        rclpy.init()
        if 'composed' in graphs:
            composed = Context()
            rclpy.init(context=composed,
                       domain_id=(int(os.environ.get('ROS_DOMAIN_ID', '0')) + 1) % 233)
        first_episode = 1
        for mode in modes:
            inproc[mode], start = train_steps(
                SctGymEnv(InProcessBackend('sct-shaped'), scene_seed=lambda e: e),
                args.steps, args.learning_starts, args.seed, mode)
            print(f'in-process, {MODES[mode]}: {inproc[mode]:.1f} steps/s (start-up '
                  f'{start:.1f} s)', flush=True)
            for form in graphs:
                context = composed if form == 'composed' else None
                node = rclpy.create_node(f'bench_graph_learner_{mode}', context=context)
                # No recorder runs here (record=False): the backend is told so instead of
                # looking for one for GraphBackend.RECORDER_DISCOVERY seconds at the start of
                # the timing.
                backend = GraphBackend(node, 3, recorder='')
                hosted = None
                if form == 'composed':
                    # New nodes for each mode: their episodes start at 1 again.  A quiet
                    # console: none of their INFO lines (one per episode).
                    for name in ('sct_engine', 'sim'):
                        rclpy.logging.set_logger_level(name, LoggingSeverity.WARN)
                    hosted = host_robot_side(opts, composed, backend.executor)
                    first = 1
                else:
                    first = first_episode
                env = SctGymEnv(backend, first_episode=first,
                                scene_seed=lambda e, first=first: e - first + 1)
                profile = None
                if args.profile and mode == 'sequential':
                    pids = ({'composed': os.getpid()} if form == 'composed' else
                            {'learner': os.getpid(), **{c.label: c.proc.pid for c in children}})
                    profile = Profiler(pathlib.Path(args.profile) / form, pids)
                over[form][mode], start = train_steps(env, args.steps, args.learning_starts,
                                                      args.seed, mode)
                if profile is not None:
                    summaries.append(profile.stop(args.steps))
                if form == 'processes':
                    first_episode = env.next_episode
                env.close()
                if hosted is not None:
                    hosted.close()
                node.destroy_node()
                under = ' (under the profiler)' if profile else ''
                print(f'graph ({form}), {MODES[mode]}: {over[form][mode]:.1f} steps/s{under} '
                      f'(start-up {start:.1f} s)', flush=True)
        if composed is not None:
            rclpy.shutdown(context=composed)
        rclpy.try_shutdown()
    finally:
        graph.stop()
    base = inproc['sequential']
    for form in graphs:
        print(f'sequential graph ({form}) / in-process: {over[form]["sequential"] / base:.3f} '
              f'(goal >= 0.9)')
    for mode in (m for m in modes if m != 'sequential'):
        print(f'{MODES[mode]}, in process / sequential in-process: {inproc[mode] / base:.3f}')
        for form in graphs:
            print(f'{MODES[mode]}, graph ({form}) / sequential in-process: '
                  f'{over[form][mode] / base:.3f} (goal >= 1.2)')
    print(f'node logs: {logs}/<node>.log')
    if summaries:
        print('\n'.join(summaries))
        print(f'profiles: {args.profile}/<graph>/<process>.txt (py-spy collapsed stacks)')
    return 0


GRAPHS = ('composed', 'processes')
MODES = {'sequential': 'sequential', 'thread': 'overlapped (learner thread)',
         'process': 'overlapped (learner process)'}


if __name__ == '__main__':
    sys.exit(main())
