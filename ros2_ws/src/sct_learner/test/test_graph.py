"""One graph for bringup and the launch files (sct_learner.graph): same arguments, same nodes,
same parameters; the launch files are made from it.  No ROS processes: plain data."""
import ast
import dataclasses
import pathlib

import pytest
import yaml

from sct_learner import bringup
from sct_learner.graph import (ARGUMENTS, GraphOptions, arguments_for, graph_nodes,
                               options_from_strings, parameter_text, ready_conditions, resolved,
                               robot_nodes)

LAUNCH = pathlib.Path(__file__).resolve().parent.parent / 'launch'

# Launch-argument values a user might give, for both robots.
CASES = [
    ('sim', {}),
    ('sim', {'condition': 'sparse', 'seed': '7', 'episodes': '40', 'run': 'r1'}),
    ('sim', {'feedback': 'operator', 'sim_mode': 'realtime', 'record': 'false',
             'runs_dir': '/tmp/x runs', 'bags_dir': 'b', 'config': 'learner.yaml', 'run': '123'}),
    ('sim', {'resume': 'old-run', 'condition': 'sct-sparse'}),
    ('real', {'bridge_config': 'my_bridge.yaml', 'run': 'real-1'}),
    ('real', {'resume': 'real-1', 'record': 'false', 'seed': '2'}),
    ('sim', {'compose': 'true', 'condition': 'shaped', 'run': 'c'}),
    ('sim', {'compose': 'true', 'record': 'false', 'run': 'c'}),
]


def bringup_argv(robot, values):
    """The bringup command line for launch-argument values: --<name with dashes> <value>."""
    argv = ['--robot', robot]
    for name, value in values.items():
        argv += ['--' + name.replace('_', '-'), value]
    return argv


def fixed_name(opts):
    return dataclasses.replace(opts, run=opts.run or 'named')


@pytest.mark.parametrize('robot,values', CASES)
def test_bringup_and_launch_arguments_give_the_same_nodes_and_parameters(robot, values,
                                                                         tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from_launch = fixed_name(resolved(options_from_strings(values, robot)))
    from_bringup = fixed_name(bringup.options(bringup.parse_args(bringup_argv(robot, values))))
    assert from_bringup == from_launch
    nodes = graph_nodes(from_launch)
    assert nodes == graph_nodes(from_bringup)
    labels = [n.label for n in nodes]
    record = from_launch.record
    robot_node = 'sim' if robot == 'sim' else 'bridge'
    robot_side = [] if from_launch.compose else ['engine', robot_node]
    assert labels == robot_side + (['record'] if record else []) + ['train']
    by = {n.label: n for n in nodes}
    train = list(by['train'].arguments)
    assert ('--compose' in train) is from_launch.compose
    if from_launch.compose:   # the learner hosts what bringup would have started
        by.update({n.label: n for n in robot_nodes(from_launch)})
        services, subscribed = ready_conditions(from_launch)
        assert services == [] and subscribed == (['/sct/status'] if record else [])
    assert by['engine'].parameters['condition'] == from_launch.condition
    if record:   # the recorder stores the condition in the bag (analyze groups by it)
        assert by['record'].parameters['condition'] == from_launch.condition
    assert train[train.index('--condition') + 1] == from_launch.condition
    assert train[train.index('--seed') + 1] == str(from_launch.seed)
    if 'resume' in values:
        assert train[train.index('--resume') + 1] == values['resume']
        assert '--run' not in train
    if robot == 'sim':
        assert by['sim'].parameters['judge'] is (from_launch.feedback == 'sim')
        assert by['sim'].parameters['seed'] == from_launch.seed
    else:
        assert from_launch.feedback == 'operator'
        assert by['engine'].parameters['step_period'] > 0 and \
            by['engine'].parameters['max_steps'] > 0
        assert by['bridge'].parameter_files == tuple(
            [values['bridge_config']] if 'bridge_config' in values else [])


def test_every_launch_argument_is_a_bringup_option_with_the_same_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for robot in ('sim', 'real'):
        defaults = bringup.options(bringup.parse_args(['--robot', robot, '--run', 'x']))
        assert defaults == resolved(options_from_strings({'run': 'x'}, robot))
    help_text = _help()
    for a in ARGUMENTS:
        assert a.flag in help_text, a.flag


def _help():
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        bringup.parse_args(['--help'])
    return out.getvalue()


def test_parameters_reach_the_nodes_with_their_types():
    """rcl reads `-p name:=text` as YAML: each text must read back as the spec's value."""
    opts = dataclasses.replace(GraphOptions(run='007', bags_dir='true', sim_mode='realtime'))
    for node in graph_nodes(opts):
        argv = node.ros_arguments()
        pairs = [argv[i + 1] for i, x in enumerate(argv) if x == '-p']
        assert len(pairs) == len(node.parameters)
        for text, (name, value) in zip(pairs, node.parameters.items()):
            key, _, raw = text.partition(':=')
            assert key == name
            back = yaml.safe_load(raw)
            assert back == value and type(back) is type(value), (name, raw)
    with pytest.raises(ValueError, match='not a bool, number, string'):
        parameter_text([1, 2])


@pytest.mark.parametrize('condition,guarded', [('sct-shaped', True), ('sct-sparse', True),
                                               ('shaped', False), ('sparse', False)])
def test_the_sim_guards_the_arm_in_the_sct_conditions_only(condition, guarded):
    opts = resolved(GraphOptions(condition=condition))
    sim = next(n for n in graph_nodes(opts) if n.label == 'sim')
    assert sim.parameters['clearance_filter'] is guarded
    assert sim.parameters['beyond_reach'] == ('hold' if guarded else 'nearest')


@pytest.mark.parametrize('robot,values,message', [
    ('sim', {'seed': 'three'}, "seed expects an integer, got 'three'"),
    ('sim', {'condition': 'sct'}, "condition 'sct' is not one of"),
    ('sim', {'record': 'yes'}, "record 'yes' is not one of true, false"),
    ('sim', {'episodes': '0'}, 'episodes must be at least 1, got 0'),
    ('sim', {'bridge_config': 'b.yaml'}, "unknown argument.* bridge_config for robot 'sim'"),
    ('real', {'sim_mode': 'realtime'}, "unknown argument.* sim_mode for robot 'real'"),
    ('real', {'feedback': 'sim'}, "feedback 'sim': on the real robot a person judges"),
    ('sim', {'run': 'a', 'resume': 'b'}, "run 'a' and resume 'b' name different runs"),
    ('sim', {'compose': 'true', 'sim_mode': 'realtime'},
     "compose hosts the lock-step sim only, not robot 'sim' in sim_mode 'realtime'"),
    ('real', {'compose': 'true'}, "unknown argument.* compose for robot 'real'"),
])
def test_bad_arguments_are_refused_naming_the_value(robot, values, message):
    with pytest.raises(ValueError, match=message):
        options_from_strings(values, robot)


def test_bringup_refuses_a_bad_option_with_one_line(capsys):
    assert bringup.main(['bringup', '--seed', 'x', '--run', 'bad']) == 2
    assert "bringup: seed expects an integer, got 'x'" in capsys.readouterr().err


def test_a_resumed_run_records_a_new_bag_beside_the_old_one(tmp_path):
    (tmp_path / 'bags' / 'r').mkdir(parents=True)
    opts = resolved(GraphOptions(resume='r', bags_dir=str(tmp_path / 'bags')))
    record = next(n for n in graph_nodes(opts) if n.label == 'record')
    bag = pathlib.Path(record.parameters['output'])
    assert bag.parent == tmp_path / 'bags' and bag.name.startswith('r-resumed-')


@pytest.mark.parametrize('name,robot', [('train.launch.py', 'sim'), ('robot.launch.py', 'real')])
def test_launch_files_are_made_from_the_shared_graph(name, robot):
    """Each launch file's generate_launch_description is launch_description(<its robot>)."""
    tree = ast.parse((LAUNCH / name).read_text())
    gen = next(f for f in tree.body if isinstance(f, ast.FunctionDef)
               and f.name == 'generate_launch_description')
    ret = gen.body[-1]
    assert isinstance(ret, ast.Return) and isinstance(ret.value, ast.Call)
    assert ret.value.func.id == 'launch_description'
    assert [a.value for a in ret.value.args] == [robot]
    imports = [n for n in tree.body if isinstance(n, ast.ImportFrom)]
    assert [(i.module, [a.name for a in i.names]) for i in imports] == \
        [('sct_learner.launch_graph', ['launch_description'])]


@pytest.mark.parametrize('robot', ['sim', 'real'])
def test_launch_description_declares_and_starts_the_graph(robot, tmp_path, monkeypatch):
    """With the launch system installed (a full ROS 2 install), evaluate the launch file."""
    pytest.importorskip('launch_ros')
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch_ros.actions import Node
    from sct_learner.launch_graph import launch_description

    monkeypatch.chdir(tmp_path)
    entities = launch_description(robot).entities
    declared = [e for e in entities if isinstance(e, DeclareLaunchArgument)]
    assert [(d.name, d.default_value[0].text if d.default_value else '') for d in declared] == \
        [(a.name, a.default) for a in arguments_for(robot)]
    context = LaunchContext()
    for d in declared:
        context.launch_configurations[d.name] = d.default_value[0].text
    context.launch_configurations['run'] = 'named'
    opaque = next(e for e in entities if isinstance(e, OpaqueFunction))
    nodes = [a for a in opaque.execute(context) if isinstance(a, Node)]
    specs = graph_nodes(resolved(options_from_strings({'run': 'named'}, robot)))
    assert [(n.node_package, n.node_executable) for n in nodes] == \
        [(s.package, s.executable) for s in specs]
