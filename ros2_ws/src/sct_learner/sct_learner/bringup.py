"""`ros2 run sct_learner bringup`: start the training graph without `ros2 launch`.

Pip installs of ROS 2 have no launch system, so this starts the nodes that
sct_learner.graph describes (the same description train.launch.py and robot.launch.py are
made from) as separate processes: sct_engine, the sim (lock-step or real time) or sara_bridge,
the bag recorder and the learner.  It waits until each one is on the graph, writes each node's
output to runs/<run>/logs/<node>.log, shows a progress bar with the warnings and errors above
it, and shuts every node down when the learner ends, on Ctrl-C, or on SIGTERM.  A node that
dies with an error is reported with its exit code and log file.  Children die with this process
even if it is killed (PR_SET_PDEATHSIG), so no node is left orphaned.
"""
from __future__ import annotations

import argparse
import ctypes
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid=None):
    """Have the kernel send this process SIGTERM when its parent dies (PR_SET_PDEATHSIG), so
    a killed parent leaves no child running.  With `parent_pid`, a parent that died before
    the request was made ends this process at once."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)


def find_executable(package: str, name: str) -> pathlib.Path:
    """<prefix>/lib/<package>/<name> for the first prefix of AMENT_PREFIX_PATH with the package."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        index = pathlib.Path(prefix, 'share/ament_index/resource_index/packages', package)
        if index.is_file():
            exe = pathlib.Path(prefix, 'lib', package, name)
            if exe.is_file():
                return exe
            raise FileNotFoundError(f'package {package} has no executable {name} ({exe})')
    raise FileNotFoundError(f'package {package} is not on AMENT_PREFIX_PATH: source '
                            f'tools/env.sh (or install/setup.bash) first')


class Child:
    """One node process; its output goes line by line to ``sink(label, line)``, or to this
    terminal with a name prefix when there is no sink."""

    def __init__(self, label: str, argv: list[str], stream: bool = True, sink=None):
        self.label = label
        self.argv = argv
        self.sink = sink or (lambda label, line: print(f'[{label}] {line}', flush=True))
        self.interrupted = False
        self.proc = subprocess.Popen(
            argv, stdout=subprocess.PIPE if stream else None,
            stderr=subprocess.STDOUT if stream else None, stdin=subprocess.DEVNULL,
            start_new_session=True, preexec_fn=die_with_parent)
        self.thread = None
        if stream:
            self.thread = threading.Thread(target=self._pump, daemon=True)
            self.thread.start()

    def _pump(self):
        for raw in iter(self.proc.stdout.readline, b''):
            self.sink(self.label, raw.decode(errors='replace').rstrip('\n'))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def interrupt(self):
        if self.alive():
            self.interrupted = True
            try:
                os.killpg(self.proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    def kill(self):
        if self.alive():
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def died_badly(self) -> bool:
        """Exited with an error of its own: not 0, and not the SIGINT bringup sent it."""
        code = self.proc.poll()
        if code is None or code == 0:
            return False
        return not (self.interrupted and code in (130, -signal.SIGINT))


class Graph:
    """Children started in order and stopped in reverse order."""

    def __init__(self, shutdown_timeout: float = 15.0, sink=None):
        self.children: list[Child] = []
        self.shutdown_timeout = shutdown_timeout
        self.sink = sink

    def start(self, label, package, exe, *args, stream=True) -> Child:
        child = Child(label, [str(find_executable(package, exe)), *args], stream=stream,
                      sink=self.sink)
        self.children.append(child)
        return child

    def start_node(self, spec) -> Child:
        """Start one sct_learner.graph.NodeSpec."""
        return self.start(spec.label, spec.package, spec.executable, *spec.ros_arguments())

    def stop(self):
        for child in reversed(self.children):
            child.interrupt()
        deadline = time.monotonic() + self.shutdown_timeout
        for child in reversed(self.children):
            try:
                child.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f'bringup: {child.label} did not stop within '
                         f'{self.shutdown_timeout:.0f} s; killing it')
                child.kill()
                child.proc.wait(5)
        for child in self.children:
            if child.thread:
                child.thread.join(timeout=2)

    def say(self, line: str):
        if self.sink:
            self.sink('bringup', line)
        else:
            print(line, flush=True)


def wait_ready(graph: Graph, services: list[str], subscribed: list[str], timeout: float):
    """Wait until the services are served and the topics have subscribers, or raise."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bringup_probe', context=ctx)
    try:
        deadline = time.monotonic() + timeout
        while True:
            dead = [c.label for c in graph.children if not c.alive()]
            if dead:
                raise RuntimeError(f'{", ".join(dead)} exited during start-up')
            served = {name for name, _ in node.get_service_names_and_types()}
            missing = [s for s in services if s not in served]
            missing += [t for t in subscribed if node.count_subscribers(t) == 0]
            if not missing:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f'graph not ready after {timeout:.0f} s: missing '
                                   f'{", ".join(missing)}')
            time.sleep(0.2)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def parse_args(argv):
    """bringup's options: one flag per launch argument (sct_learner.graph.ARGUMENTS)."""
    from sct_learner.graph import ARGUMENTS, ROBOTS
    p = argparse.ArgumentParser(
        prog='ros2 run sct_learner bringup',
        description='Start the training graph of sct_learner.graph (engine, sim or sara_bridge, '
                    'recorder, train) as separate processes, show a progress bar with the '
                    'warnings and errors above it, write each node\'s log to '
                    'runs/<run>/logs/<node>.log, and stop them all at the end. The same graph '
                    'as `ros2 launch sct_learner train.launch.py` (robot sim) and '
                    'robot.launch.py (robot real). Arguments after -- go to train.')
    p.add_argument('--robot', default='sim', choices=ROBOTS,
                   help="sim: the MuJoCo sim; real: sara_bridge to a real arm, judged by a "
                        "person with `ros2 run sct_learner operator` (another terminal)")
    for a in ARGUMENTS:
        p.add_argument(a.flag, dest=a.name, default=None, choices=a.choices or None,
                       help=f'{a.description} (default {a.default!r})')
    p.add_argument('--no-record', dest='record', action='store_const', const='false',
                   help='the same as --record false')
    p.add_argument('--ready-timeout', type=float, default=60.0,
                   help='seconds to wait for the graph before the learner starts')
    p.add_argument('train_args', nargs=argparse.REMAINDER,
                   help='-- followed by arguments for train')
    return p.parse_args(argv)


def options(args):
    """The run's sct_learner.graph.GraphOptions from parsed arguments, run name resolved."""
    from sct_learner.graph import ARGUMENT_NAMES, options_from_strings, resolved
    given = {name: getattr(args, name) for name in ARGUMENT_NAMES
             if getattr(args, name) is not None}
    return resolved(options_from_strings(given, args.robot))


class Console:
    """Every line of every node into runs/<run>/logs/<label>.log; warnings, errors and
    non-ROS lines (tracebacks) also on this terminal, above the progress bar once it shows."""

    def __init__(self, log_dir: pathlib.Path):
        self.log_dir = log_dir
        log_dir.mkdir(parents=True, exist_ok=True)
        self.files = {}
        self.lock = threading.Lock()
        self.progress = None

    def __call__(self, label: str, line: str, force: bool = False):
        from sct_learner.console import shown_on_console
        with self.lock:
            if label not in self.files:
                self.files[label] = open(self.log_dir / f'{label}.log', 'a', buffering=1)
            self.files[label].write(line + '\n')
            if force or label == 'bringup' or shown_on_console(line):
                text = line if label == 'bringup' else f'[{label}] {line}'
                if self.progress is not None:
                    self.progress.write(text)
                else:
                    print(text, flush=True)

    def follow(self, run_dir: pathlib.Path, episodes, follower):
        """Show the progress bar once the learner wrote its run settings; then update it."""
        from sct_learner.console import EpisodeProgress
        if self.progress is None:
            config = run_dir / 'config.yaml'
            if not config.exists():
                return
            import yaml
            try:
                train = yaml.safe_load(config.read_text())['train']
            except (OSError, yaml.YAMLError, KeyError, TypeError):
                return          # being written
            with self.lock:
                self.progress = EpisodeProgress(
                    episodes or train['episodes'], follower.skip_existing(),
                    window=train['stop_window'], desc=train['condition'])
            return
        for record in follower.poll():
            with self.lock:
                self.progress.update(record)

    def close(self):
        with self.lock:
            if self.progress is not None:
                self.progress.close()
                self.progress = None
            for f in self.files.values():
                f.close()
            self.files.clear()


def where(opts, run_dir: pathlib.Path) -> list[str]:
    """The closing lines of a run: where its results are (those that were written)."""
    kept = [name for name in ('episodes.jsonl', 'config.yaml', 'model.zip', 'checkpoints')
            if (run_dir / name).exists()]
    lines = [f'bringup: run         {run_dir}/ ({", ".join(kept)})']
    bags = sorted(pathlib.Path(opts.bags_dir).glob(f'{opts.run_name}*')) if opts.record else []
    if bags:
        lines.append(f'bringup: bag         {bags[-1]}  (episode table and plots: ros2 run '
                     f'sct_learner analyze {bags[-1]})')
    if (run_dir / 'learning_curves.png').exists():
        lines.append(f'bringup: plots       {run_dir / "learning_curves.png"}')
    if (run_dir / 'tensorboard').exists():
        lines.append(f'bringup: TensorBoard tensorboard --logdir {run_dir / "tensorboard"}')
    lines.append(f'bringup: node logs   {run_dir / "logs"}/<node>.log')
    return lines


def resume_command(opts) -> str:
    """The bringup command that continues this run with the same graph."""
    from sct_learner.graph import GraphOptions
    defaults = GraphOptions()
    argv = ['ros2 run sct_learner bringup', '--resume', opts.run_name]
    if opts.robot != defaults.robot:
        argv += ['--robot', opts.robot]
    for name in ('condition', 'seed', 'feedback', 'sim_mode', 'teleop', 'runs_dir', 'bags_dir',
                 'config', 'bridge_config'):
        value = getattr(opts, name)
        if value != getattr(defaults, name) and not (opts.robot == 'real' and name == 'feedback'):
            argv += ['--' + name.replace('_', '-'), str(value)]
    if not opts.record:
        argv += ['--record', 'false']
    return ' '.join(argv)


def exit_text(code: int) -> str:
    if code < 0:
        try:
            return f'was killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'was killed by signal {-code}'
    return f'exited with code {code}'


def main(argv=None):
    from rclpy.utilities import remove_ros_args
    args = parse_args(remove_ros_args(sys.argv if argv is None else argv)[1:])
    from sct_learner.console import LogFollower
    from sct_learner.graph import graph_nodes, ready_conditions
    try:
        opts = options(args)
        nodes = graph_nodes(opts)
    except ValueError as exc:
        print(f'bringup: {exc}', file=sys.stderr, flush=True)
        return 2
    run_dir = pathlib.Path(opts.runs_dir) / opts.run_name
    console = Console(run_dir / 'logs')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    console('bringup', f'bringup: run {opts.run_name} ({opts.robot}, {opts.condition}, seed '
                       f'{opts.seed}), ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}, '
                       f'discovery {os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]}; node logs in '
                       f'{run_dir / "logs"}')
    graph = Graph(sink=console)
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    *others, train = nodes
    train_extra = [a for a in args.train_args if a != '--']
    code = 1
    learner = None
    try:
        for spec in others:
            graph.start_node(spec)
        wait_ready(graph, *ready_conditions(opts), args.ready_timeout)
        console('bringup', f'bringup: {", ".join(s.label for s in others) or "nothing else"} '
                           f'ready; starting train'
                           + (' (hosting sct_engine and the sim)' if opts.compose else ''))
        if opts.teleop == 'keyboard':
            console('bringup', 'bringup: a person drives through the keyboard: run `ros2 run '
                               'sct_learner teleop` in another terminal'
                    + (f' ({opts.record_demos} demonstration episodes)' if opts.record_demos
                       else ' (key t takes over from the policy and hands back)'))
        if opts.feedback == 'operator':
            console('bringup', 'bringup: episodes are judged by a person: run `ros2 run '
                               'sct_learner operator` in another terminal')
        learner = graph.start(train.label, train.package, train.executable,
                              *train.arguments, *train_extra,
                              *train.ros_arguments()[len(train.arguments):])
        follower = LogFollower(run_dir / 'episodes.jsonl')
        crashed = False
        while learner.alive() and not stop.is_set():
            console.follow(run_dir, opts.episodes, follower)
            dead = [c for c in graph.children if c is not learner and not c.alive()]
            if dead:
                # Nothing more of the run would be recorded or answered: stop it there, so
                # that log, checkpoint and bag end together; --resume continues it.
                console('bringup', f'bringup: {", ".join(c.label for c in dead)} exited while '
                                   f'training; stopping the learner')
                learner.interrupt()
                crashed = True
                break
            time.sleep(0.2)
        if stop.is_set():
            console('bringup', 'bringup: interrupted; stopping the graph')
            learner.interrupt()
        try:
            learner.proc.wait(60 if stop.is_set() or crashed else None)
        except subprocess.TimeoutExpired:
            learner.kill()
            learner.proc.wait(5)
        if learner.thread:
            learner.thread.join(timeout=5)
        console.follow(run_dir, opts.episodes, follower)
    except (RuntimeError, FileNotFoundError) as exc:
        console('bringup', f'bringup: {exc}')
    finally:
        failed = [c for c in graph.children if c.died_badly()]
        graph.stop()
        if console.progress is not None:
            console.progress.close()
            console.progress = None
    for child in failed:
        console('bringup', f'bringup: {child.label} {exit_text(child.proc.returncode)}; its '
                           f'log: {run_dir / "logs" / (child.label + ".log")}')
    # A node that fails only while bringup stops it has done its part: reported, not fatal.
    for child in graph.children:
        if child.died_badly() and child not in failed:
            console('bringup', f'bringup: {child.label} {exit_text(child.proc.returncode)} '
                               f'while the graph stopped; its log: '
                               f'{run_dir / "logs" / (child.label + ".log")}')
    if learner is not None and not failed and (learner.proc.returncode == 0 or stop.is_set()):
        code = 0
    if learner is not None and (run_dir / 'config.yaml').exists():
        for line in where(opts, run_dir):
            console('bringup', line)
        if (code != 0 or stop.is_set()) and not opts.record_demos:
            console('bringup', f'bringup: continue the run with `{resume_command(opts)}`')
    console.close()
    return code


if __name__ == '__main__':
    sys.exit(main())
