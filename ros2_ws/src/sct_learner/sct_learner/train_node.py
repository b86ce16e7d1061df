"""`ros2 run sct_learner train`: SAC through the ROS graph.

Settings come from the dataclass defaults, then --config YAML (or the ROS parameter
config_file), then ROS parameters (train fields by name, SAC fields as sac.<name>), then the
command-line flags.  ``--resume <run>`` continues a run: episode numbering goes on from its
log, model and replay buffer come from its latest checkpoint.
"""
from __future__ import annotations

import dataclasses
import pathlib
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from sct_core.param_spec import Param, ParamError, argument_parser, dataclass_params
from sct_core.ros_params import declare_strict

from sct_learner.config import (CONDITIONS, FEEDBACK, TELEOP, SacConfig, TrainConfig, load_yaml,
                                merged)


#: The learner's ROS parameters: train fields by name, SAC fields as sac.<name>.
PARAMETERS = (Param('config_file', '', 'YAML file with sections train: and sac:'),
              *dataclass_params(TrainConfig), *dataclass_params(SacConfig, 'sac.'))


def parse_args(argv):
    p = argument_parser(
        'sct_learner', 'train',
        'Train SAC on the SCT task through the ROS graph (sct_engine + sim or sara_bridge must '
        'be running; `make train` starts them).', PARAMETERS)
    p.add_argument('--config', help='YAML file with sections train: and sac:')
    p.add_argument('--condition', choices=CONDITIONS, help='reward / template condition')
    p.add_argument('--episodes', type=int, help='episode budget of the run')
    p.add_argument('--seed', type=int, help='seed of the policy and the scenes')
    p.add_argument('--run', help='run name (folder under --runs-dir)')
    p.add_argument('--runs-dir', help='folder of the run folders (default runs)')
    p.add_argument('--resume', metavar='RUN', help='continue the run RUN from its checkpoint')
    p.add_argument('--feedback', choices=FEEDBACK, help='who judges episodes')
    p.add_argument('--stop-success-rate', type=float, help='stop rule threshold (0 = off)')
    p.add_argument('--stop-window', type=int, help='episodes in the stop-rule window')
    p.add_argument('--learning-starts', type=int, help='SAC learning_starts')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--compose', action='store_true',
                   help="host sct_engine and the lock-step sim in this process, their nodes on "
                        "the learner's executor (start no engine or sim beside it): the same "
                        "nodes and messages without a hop between processes; a failure of "
                        "either ends the run")
    p.add_argument('--teleop', choices=TELEOP,
                   help="a person at `ros2 run sct_learner teleop`: 'interventions' (take over "
                        "and hand back at any step) or 'demos' (the person drives every step, "
                        "nothing is learned: a demonstration recording)")
    p.add_argument('--demos', nargs='+', metavar='BAG', default=[],
                   help='fill the replay buffer with the demonstration episodes of these bags '
                        '(recorded with `bringup --record-demos N`; rewards recomputed for the '
                        "run's condition) before learning starts")
    return p.parse_args(argv)


def cli_overrides(args) -> tuple[dict, dict]:
    train = {k: v for k, v in dict(
        condition=args.condition, episodes=args.episodes, seed=args.seed, run=args.run,
        runs_dir=args.runs_dir, feedback=args.feedback,
        stop_success_rate=args.stop_success_rate, stop_window=args.stop_window,
        teleop=args.teleop).items()
        if v is not None}
    if args.resume:
        train['run'] = args.resume
    if args.no_progress:
        train['progress'] = False
    sac = {'learning_starts': args.learning_starts} if args.learning_starts is not None else {}
    return train, sac


class LearnerNode(Node):
    """Holds the parameters; the training loop itself is sct_learner.training (ROS-free)."""

    def __init__(self, argv=None):
        super().__init__('train')
        self.values = declare_strict(self, PARAMETERS, argv)
        self.run_dir = None
        """The run's folder once its settings are known."""

    def overrides(self, prefix: str, cls) -> dict:
        """Parameters set explicitly (on the command line or a params file)."""
        out = {}
        defaults = cls()
        for f in dataclasses.fields(cls):
            value = self.values[prefix + f.name]
            if value != getattr(defaults, f.name):
                out[f.name] = value
        return out


def configure(node: LearnerNode, args) -> tuple[TrainConfig, SacConfig]:
    train, sac = TrainConfig(), SacConfig()
    config_file = args.config or node.values['config_file']
    if config_file:
        train, sac = load_yaml(config_file)
    train = merged(train, node.overrides('', TrainConfig), 'ROS parameters')
    sac = merged(sac, node.overrides('sac.', SacConfig), 'ROS parameters (sac.)')
    cli_train, cli_sac = cli_overrides(args)
    train = merged(train, cli_train, 'command line').validate()
    sac = merged(sac, cli_sac, 'command line')
    return train, sac


def main(argv=None):
    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    try:
        node = LearnerNode(argv)
    except ParamError as exc:  # an unknown or wrong-typed parameter: one line, nothing runs
        print(exc, file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    code = 0
    interrupted = False
    try:
        code = run(node, args)
    except (KeyboardInterrupt, ExternalShutdownException):
        # Ctrl-C is the normal way to stop a run: exit 0, and say what there is to resume.
        interrupted = True
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if interrupted:
        # rclpy is shut down: log without the node, so nothing goes to the dead /rosout.
        rclpy.logging.get_logger('train').info(
            'interrupted; ' + resume_hint(node.run_dir, 'the run was checkpointed'))
    return code


def resume_hint(run_dir, done: str) -> str:
    """How to continue, when there is a run to continue."""
    if run_dir is not None and (run_dir / 'config.yaml').exists():
        return f'{done}; continue it with --resume {run_dir.name}'
    return 'no run was started'


def load_demos(bags, condition: str, log) -> tuple[list, list]:
    """(transitions, sources) of the demonstration episodes of `bags`, rewarded for
    `condition`; ValueError when a bag has none."""
    from sct_learner.bags.demos import demos_from_bag
    from sct_learner.demos import all_transitions, replay_engine
    engine = replay_engine(condition)
    transitions, sources = [], []
    for bag in bags:
        demos, skipped = demos_from_bag(bag, engine.template.target_frame)
        for line in skipped:
            log.warning(f'{bag}: not a demonstration: {line}')
        if not demos:
            raise ValueError(f'demonstration bag {bag} holds no demonstration episode'
                             + (f' ({"; ".join(skipped[:3])})' if skipped else ''))
        transitions += all_transitions(demos, engine)
        sources += [{'source': d.source, 'outcome': d.outcome, 'length': d.length}
                    for d in demos]
    log.info(f'{len(sources)} demonstration episodes ({len(transitions)} transitions) from '
             f'{len(bags)} bag(s), rewards of {condition}')
    return transitions, sources


def host_robot_side(node: LearnerNode, backend, train_cfg: TrainConfig):
    """sct_engine and the lock-step sim of the run (sct_learner.hosted) on the backend's
    executor."""
    from sct_learner.graph import GraphOptions
    from sct_learner.hosted import host_robot_side as host
    hosted = host(GraphOptions(condition=train_cfg.condition, seed=train_cfg.seed,
                               feedback=train_cfg.feedback), node.context, backend.executor)
    node.get_logger().info('hosting ' + ', '.join(n.get_name() for n in hosted.nodes) +
                           ' in this process')
    return hosted


def run(node: LearnerNode, args) -> int:
    from sct_core.engine import SctEngine, default_template_for
    from sct_core.loader import load_template
    from sct_sim.env import SctGymEnv
    from sct_learner.graph_backend import GraphBackend, GraphError
    from sct_learner.training import default_run_name, drive, train

    log = node.get_logger()
    try:
        train_cfg, sac_cfg = configure(node, args)
    except ValueError as exc:
        log.error(str(exc))
        return 2
    name = train_cfg.run or default_run_name(train_cfg)
    node.run_dir = pathlib.Path(train_cfg.runs_dir) / name
    train_cfg = dataclasses.replace(train_cfg, run=node.run_dir.name)
    template = load_template(default_template_for(train_cfg.condition))
    n_inputs = SctEngine(template, train_cfg.condition).n_inputs
    demos = None
    if args.demos:
        if args.resume or train_cfg.teleop == 'demos':
            log.error('--demos fills the buffer of a new learning run: not with --resume (the '
                      'checkpointed buffer has them) or --teleop demos')
            return 2
        try:
            demos = load_demos(args.demos, train_cfg.condition, log)
        except ValueError as exc:
            log.error(str(exc))
            return 2
    backend = GraphBackend(node, n_inputs, step_timeout=train_cfg.step_timeout,
                           reset_timeout=train_cfg.reset_timeout,
                           reset_retry=train_cfg.reset_retry, feedback=train_cfg.feedback,
                           outcome_timeout=train_cfg.outcome_timeout,
                           condition=train_cfg.condition)
    log.info(f'waiting for the graph (condition {train_cfg.condition}, feedback '
             f'{train_cfg.feedback})')

    def on_episode(record, rate):
        if not train_cfg.progress:
            log.info(f'episode {record.episode}: {record.outcome} return {record.ret:.2f} '
                     f'length {record.length} success rate {rate:.2f}')

    person = None
    if train_cfg.teleop != 'off':
        backend.enable_teleop(always=train_cfg.teleop == 'demos')
        person = backend
        log.info('a person drives ' + ('every step (demonstration recording)'
                                       if train_cfg.teleop == 'demos' else
                                       'when they take over (teleop: key t or the Joy button)'))

    def make_env(first):
        return SctGymEnv(backend, first_episode=first, person=person)

    hosted = None
    try:
        if args.compose:
            hosted = host_robot_side(node, backend, train_cfg)
        backend.wait_for_graph(train_cfg.reset_timeout)
        if train_cfg.teleop == 'demos':
            result = drive(make_env, train_cfg, sac_cfg, on_episode=on_episode)
        else:
            result = train(make_env, train_cfg, sac_cfg, resume=bool(args.resume),
                           on_episode=on_episode, demos=demos)
    except GraphError as exc:
        log.error(f'the graph stopped answering: {exc}. '
                  f'{resume_hint(node.run_dir, "The run is checkpointed")}')
        return 3
    except ValueError as exc:
        log.error(str(exc))
        return 2
    finally:
        if hosted is not None:
            hosted.close()
    log.info(f'run {result.run_dir}: {result.episodes} episodes, success rate '
             f'{result.success_rate:.2f} over the last {train_cfg.stop_window}, '
             f'episodes to {train_cfg.stop_success_rate or 0.9:.2f}: '
             f'{result.episodes_to_threshold}, wall time {result.wall_time:.0f} s, '
             f'{result.steps_total} steps')
    print(f'RUN_DIR {result.run_dir}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
