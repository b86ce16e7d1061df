"""The training graph as plain data: the one description `bringup` and the launch files use.

``ARGUMENTS`` lists the options of a run (each one a `bringup` flag and a launch argument of the
same name); ``GraphOptions`` holds their values; ``graph_nodes`` turns them into the nodes to
start, each a ``NodeSpec`` (package, executable, command-line arguments, ROS parameters,
parameter files).  `bringup` starts each spec as a process; ``train.launch.py`` and
``robot.launch.py`` turn each into a ``launch_ros.actions.Node``.  Neither adds a node or a
parameter of its own, so the two cannot drift apart.

Two robots:
  sim   engine + sim (lock-step or real time) + recorder + learner; composed (lock-step only),
        recorder + a learner that hosts the engine and the sim (``robot_nodes``)
  real  engine + sara_bridge + recorder + learner; a person judges episodes with
        `ros2 run sct_learner operator` in a terminal of their own (docs/real-robot.md)

ROS-free: no rclpy, no launch; a test compares the graphs without either.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import time
from typing import Optional

import yaml

from sct_learner.config import CONDITIONS, FEEDBACK

SIM_MODES = ('lockstep', 'realtime')
#: Where a person's command comes from (sct_learner.teleop_node): nobody; a person at
#: `ros2 run sct_learner teleop` in another terminal; teleop from a Joy topic (a joystick or
#: SpaceMouse driver publishes /joy); teleop from /joy with the scripted stand-in for a person.
TELEOP_INPUTS = ('none', 'keyboard', 'joy', 'scripted')
ROBOTS = ('sim', 'real')

#: Topics the recorder records besides the graph's own: the scene in 3-D of the sim or the
#: bridge (visualization_msgs/MarkerArray), so a bag shows each episode in RViz or Foxglove.
RECORDED_EXTRA_TOPICS = ('/scene/markers',)

#: The real robot's session timing (docs/real-robot.md): `/robot/reset` answers only after the
#: person confirmed the scene, so engine and learner wait up to an hour for it.
REAL_RESET_TIMEOUT = 3600.0


@dataclasses.dataclass(frozen=True)
class Argument:
    """One option of a run: `bringup --<name with dashes>` and launch argument `<name>`."""

    name: str
    default: str
    """The default as the launch argument's string ('' = unset)."""
    description: str
    choices: tuple = ()

    @property
    def flag(self) -> str:
        return '--' + self.name.replace('_', '-')


ARGUMENTS = (
    Argument('condition', 'sct-shaped', 'reward / template condition', CONDITIONS),
    Argument('seed', '0', 'seed of the policy and the scenes'),
    Argument('episodes', '', "episode budget of the run ('': the learner's default or the "
                             "config file's)"),
    Argument('run', '', "run name: runs/<run>, bags/<run> ('': <condition>-s<seed>-<date>-<time>)"),
    Argument('resume', '', "continue the run of this name from its checkpoint ('': a new run)"),
    Argument('feedback', 'sim', "who judges episodes: 'sim' (the sim's automatic judge) or "
                                "'operator' (a person: run `ros2 run sct_learner operator` in "
                                "another terminal; the sim's judge is off)", FEEDBACK),
    Argument('sim_mode', 'lockstep', 'lockstep: the sim steps as fast as the CPU allows; '
                                     'realtime: on the wall clock, one RL step per 0.1 s, as on '
                                     'the real robot', SIM_MODES),
    Argument('teleop', 'none', "a person's command through teleop: 'keyboard' (run `ros2 run "
                               "sct_learner teleop` in another terminal), 'joy' (teleop from "
                               "/joy, started here), 'scripted' (teleop from /joy with the "
                               "scripted stand-in for a person); with a person the learner "
                               "takes interventions", TELEOP_INPUTS),
    Argument('record_demos', '0', 'record this many demonstration episodes, driven by the person '
                                  'through teleop, into the bag instead of training (0: train)'),
    Argument('record', 'true', 'record a bag of the run under bags_dir', ('true', 'false')),
    Argument('compose', 'false', "host sct_engine and the lock-step sim in the learner's "
                                 "process, their nodes on its executor: the same nodes and "
                                 "messages, no hop between processes (faster; one process "
                                 "fails as one)", ('true', 'false')),
    Argument('runs_dir', 'runs', 'folder of the run folders'),
    Argument('bags_dir', 'bags', 'folder of the bags'),
    Argument('config', '', "learner YAML with sections train: and sac: ('': none)"),
    Argument('bridge_config', '', "sara_bridge parameter file (robot 'real' only; '': the "
                                  "bridge's defaults, those of sct_sim/config/bridge.yaml)"),
)
ARGUMENT_NAMES = tuple(a.name for a in ARGUMENTS)
#: Arguments that mean nothing for one of the robots (the real robot has no sim mode; the sim no
#: bridge parameter file).
_NOT_FOR = {'sim': ('bridge_config',), 'real': ('sim_mode', 'compose')}


def arguments_for(robot: str) -> tuple:
    """The arguments of a robot's graph, with that robot's defaults (on the real robot a
    person judges the episodes: feedback 'operator')."""
    if robot not in ROBOTS:
        raise ValueError(f'robot {robot!r} is not one of {", ".join(ROBOTS)}')
    out = tuple(a for a in ARGUMENTS if a.name not in _NOT_FOR[robot])
    if robot == 'real':
        out = tuple(dataclasses.replace(a, default='operator') if a.name == 'feedback' else a
                    for a in out)
    return out


@dataclasses.dataclass(frozen=True)
class GraphOptions:
    """Values of ``ARGUMENTS`` for one run, checked by ``validate``."""

    robot: str = 'sim'
    condition: str = 'sct-shaped'
    seed: int = 0
    episodes: Optional[int] = None
    run: str = ''
    resume: str = ''
    feedback: str = 'sim'
    sim_mode: str = 'lockstep'
    teleop: str = 'none'
    record_demos: int = 0
    record: bool = True
    compose: bool = False
    runs_dir: str = 'runs'
    bags_dir: str = 'bags'
    config: str = ''
    bridge_config: str = ''

    def validate(self) -> 'GraphOptions':
        for name, allowed in (('robot', ROBOTS), ('condition', CONDITIONS),
                              ('feedback', FEEDBACK), ('sim_mode', SIM_MODES),
                              ('teleop', TELEOP_INPUTS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f'{name} {getattr(self, name)!r} is not one of '
                                 f'{", ".join(allowed)}')
        if self.episodes is not None and self.episodes < 1:
            raise ValueError(f'episodes must be at least 1, got {self.episodes}')
        if self.run and self.resume and self.run != self.resume:
            raise ValueError(f'run {self.run!r} and resume {self.resume!r} name different '
                             f'runs; give one of them')
        if self.robot == 'real' and self.feedback != 'operator':
            raise ValueError(f"feedback {self.feedback!r}: on the real robot a person judges "
                             f"the episodes (feedback 'operator')")
        if self.record_demos < 0:
            raise ValueError(f'record_demos must be 0 or more, got {self.record_demos}')
        if self.record_demos:
            for bad, why in ((self.teleop == 'none', "teleop 'none': nobody would drive"),
                             (not self.record, 'record false: the demonstrations would be lost'),
                             (bool(self.resume), f'resume {self.resume!r}: a recording is a '
                                                 f'new run'),
                             (self.episodes is not None, f'episodes {self.episodes}: '
                                                         f'record_demos is the episode count')):
                if bad:
                    raise ValueError(f'record_demos {self.record_demos} with {why}')
        if self.teleop == 'scripted' and not self.condition.startswith('sct-'):
            raise ValueError(f"teleop 'scripted' drives the pouring template; condition "
                             f"{self.condition!r} has none")
        if self.compose and (self.robot != 'sim' or self.sim_mode != 'lockstep'):
            raise ValueError(f"compose hosts the lock-step sim only, not robot {self.robot!r} "
                             f"in sim_mode {self.sim_mode!r}")
        if self.robot == 'sim' and self.bridge_config:
            raise ValueError(f'bridge_config {self.bridge_config!r} is for the real robot only')
        return self

    @property
    def run_name(self) -> str:
        """The run's name; empty until ``resolved``."""
        return self.resume or self.run


def options_from_strings(values: dict, robot: str) -> GraphOptions:
    """GraphOptions from launch-argument strings (unknown names and bad values are errors)."""
    arguments = arguments_for(robot)
    known = [a.name for a in arguments]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f'unknown argument(s) {", ".join(unknown)} for robot {robot!r}; known: '
                         f'{", ".join(known)}')
    v = {a.name: a.default for a in ARGUMENTS}
    v.update({a.name: a.default for a in arguments})
    v.update(values)
    for a in arguments:
        if a.choices and v[a.name] not in a.choices:
            raise ValueError(f'{a.name} {v[a.name]!r} is not one of {", ".join(a.choices)}')

    def integer(name):
        try:
            return int(v[name])
        except ValueError:
            raise ValueError(f'{name} expects an integer, got {v[name]!r}') from None

    return GraphOptions(
        robot=robot, condition=v['condition'], seed=integer('seed'),
        episodes=integer('episodes') if v['episodes'] != '' else None, run=v['run'],
        resume=v['resume'], feedback=v['feedback'], sim_mode=v['sim_mode'],
        teleop=v['teleop'], record_demos=integer('record_demos'),
        record=v['record'] == 'true', compose=v['compose'] == 'true',
        runs_dir=v['runs_dir'], bags_dir=v['bags_dir'],
        config=v['config'], bridge_config=v['bridge_config']).validate()


def default_run_name(condition: str, seed: int) -> str:
    return f'{condition}-s{seed}-{time.strftime("%Y%m%d-%H%M%S")}'


def resolved(opts: GraphOptions) -> GraphOptions:
    """The options with the run named (a new run without a name gets a dated one)."""
    if opts.run_name:
        return dataclasses.replace(opts, run=opts.run_name)
    return dataclasses.replace(opts, run=default_run_name(opts.condition, opts.seed))


def bag_path(opts: GraphOptions) -> pathlib.Path:
    """bags/<run>; a resumed run whose bag exists records a new one beside it."""
    bag = pathlib.Path(opts.bags_dir) / opts.run_name
    if opts.resume and bag.exists():
        bag = bag.with_name(f'{opts.run_name}-resumed-{int(time.time())}')
    return bag


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    """One process of the graph."""

    label: str
    """Short name for consoles and log files (logs/<label>.log)."""
    package: str
    executable: str
    arguments: tuple = ()
    """Command-line arguments before --ros-args."""
    parameters: dict = dataclasses.field(default_factory=dict)
    """ROS parameters (typed values)."""
    parameter_files: tuple = ()

    def ros_arguments(self) -> list[str]:
        """The command line after the executable, as `ros2 run` would take it."""
        out = list(self.arguments)
        if self.parameters or self.parameter_files:
            out.append('--ros-args')
            for path in self.parameter_files:
                out += ['--params-file', str(path)]
            for name, value in self.parameters.items():
                out += ['-p', f'{name}:={parameter_text(value)}']
        return out


def parameter_text(value) -> str:
    """A value as `-p name:=<text>` needs it: rcl reads the text as YAML, so a string that YAML
    would read as another type (a number, a bool) is quoted."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return json.dumps(list(value))
    if isinstance(value, str):
        try:
            plain = value != '' and yaml.safe_load(value) == value
        except yaml.YAMLError:
            plain = False
        return value if plain else json.dumps(value)
    raise ValueError(f'parameter value {value!r} is not a bool, number, string or a '
                     f'non-empty list of strings')


def engine_timing(opts: GraphOptions) -> dict:
    """sct_engine parameters that give the robot's episodes the paper's timing.

    Lock-step sim: nothing to set; the sim answers each target after one step of simulated
    time (``ticks_per_step`` ticks) and flags the timeout at ``max_steps``.  Real time (the
    sim on the wall clock, or the real robot): the robot streams a state every controller
    tick, so the engine ends a step after the step's duration of the robot's clock (one RL
    step per 0.1 s, the same motion per step as in lock-step) and truncates at the same step
    limit (docs/real-robot.md).  The numbers are the sim's own defaults
    (sct_sim.pouring.SimParams).
    """
    if opts.robot == 'sim' and opts.sim_mode == 'lockstep':
        return {}
    from sct_sim.pouring import SimParams
    sim = SimParams()
    timing = {'step_period': sim.step_duration, 'max_steps': sim.max_steps}
    if opts.robot == 'real':
        timing['reset_timeout'] = REAL_RESET_TIMEOUT
    return timing


def robot_nodes(opts: GraphOptions) -> list[NodeSpec]:
    """The robot side of a run: sct_engine and the sim (or sara_bridge), in start order."""
    from sct_core.engine import default_template_for
    nodes = [NodeSpec('engine', 'sct_core', 'sct_engine', parameters={
        'template': default_template_for(opts.condition), 'condition': opts.condition,
        **engine_timing(opts)})]
    if opts.robot == 'sim':
        # The condition's simulation: the baselines explore without the arm's clearance filter
        # and go to the nearest reachable pose past the arm's reach.
        from sct_sim.pouring import sim_params_for
        sim = sim_params_for(opts.condition)
        nodes.append(NodeSpec('sim', 'sct_sim', 'sim', parameters={
            'mode': opts.sim_mode, 'seed': opts.seed, 'judge': opts.feedback == 'sim',
            'clearance_filter': sim.clearance is not None,
            'beyond_reach': sim.controller.beyond_reach}))
    else:
        nodes.append(NodeSpec('bridge', 'sct_sim', 'sara_bridge', parameter_files=tuple(
            [opts.bridge_config] if opts.bridge_config else [])))
    return nodes


def graph_nodes(opts: GraphOptions) -> list[NodeSpec]:
    """The processes of a run, in start order (the learner last); ``opts`` must be
    ``resolved``.  Composed, the learner hosts the robot side itself (`train --compose` makes
    the same specs with ``robot_nodes``)."""
    opts = opts.validate()
    if not opts.run_name:
        raise ValueError('the run has no name: pass the options through resolved() first')
    from sct_core.engine import default_template_for
    template = default_template_for(opts.condition)
    nodes = [] if opts.compose else robot_nodes(opts)
    if opts.record:
        nodes.append(NodeSpec('record', 'sct_learner', 'record', parameters={
            'output': str(bag_path(opts)), 'condition': opts.condition,
            'topics': list(RECORDED_EXTRA_TOPICS)}))
    if opts.teleop in ('joy', 'scripted'):
        nodes.append(NodeSpec('teleop', 'sct_learner', 'teleop', parameters={
            'input': 'joy', 'inputs': 3 if template == 'pouring' else 6}))
    if opts.teleop == 'scripted':
        nodes.append(NodeSpec('person', 'sct_learner', 'scripted_person',
                              parameters={'template': template}))
    train = ['--condition', opts.condition, '--seed', str(opts.seed), '--runs-dir',
             opts.runs_dir, '--feedback', opts.feedback, '--no-progress']
    train += ['--resume', opts.resume] if opts.resume else ['--run', opts.run]
    if opts.record_demos:
        train += ['--teleop', 'demos', '--episodes', str(opts.record_demos)]
    elif opts.teleop != 'none':
        train += ['--teleop', 'interventions']
    if opts.episodes is not None:
        train += ['--episodes', str(opts.episodes)]
    if opts.config:
        train += ['--config', opts.config]
    if opts.compose:
        train += ['--compose']
    learner_parameters = {'reset_timeout': REAL_RESET_TIMEOUT} if opts.robot == 'real' else {}
    nodes.append(NodeSpec('train', 'sct_learner', 'train', arguments=tuple(train),
                          parameters=learner_parameters))
    return nodes


def ready_conditions(opts: GraphOptions) -> tuple[list[str], list[str]]:
    """(services that must be served, topics that must have a subscriber) before the learner
    starts: the engine's and the robot's reset services, and the subscriptions of the engine,
    the robot and the recorder (composed, the learner starts the engine and the sim itself)."""
    if opts.compose:
        services, subscribed = [], []
    else:
        services, subscribed = ['/sct/reset_episode', '/robot/reset'], ['/robot/target_pose',
                                                                         '/sct/action']
    if opts.record:
        subscribed.append('/sct/status')
    if opts.teleop in ('joy', 'scripted'):
        subscribed.append('/joy')
    return services, subscribed
