"""Strict parameters and uniform --help of every node, through the installed executables.

Each node lists its parameters once (``PARAMETERS`` of its module); --help, the declaration and
the checks are made from that list, so this test reads the same list to know what to expect.
"""
import importlib
import subprocess
import time

import pytest
import rclpy
from rclpy.parameter import Parameter
from rlsct_testing import executable, wait_for

# (package, executable, module with PARAMETERS, node name, a number parameter)
NODES = [
    ('sct_core', 'sct_engine', 'sct_core.engine_node', 'sct_engine', 'action_scale'),
    ('sct_sim', 'sim', 'sct_sim.sim_node', 'sim', 'max_steps'),
    ('sct_sim', 'sara_bridge', 'sct_sim.bridge.bridge_node', 'sara_bridge', 'watchdog_timeout'),
    ('sct_sim', 'sim_driver', 'sct_sim.bridge.driver_node', 'sim_driver', 'seed'),
    ('sct_learner', 'train', 'sct_learner.train_node', 'train', 'episodes'),
    ('sct_learner', 'record', 'sct_learner.bags.record_node', 'sct_recorder', 'depth'),
    ('sct_learner', 'operator', 'sct_learner.operator_node', 'operator', 'grace_period'),
    ('sct_learner', 'teleop', 'sct_learner.teleop_node', 'teleop', 'rate'),
    ('sct_learner', 'scripted_person', 'sct_learner.scripted_person_node', 'scripted_person',
     'rate'),
]
IDS = [n[1] for n in NODES]


def run(package, exe, *args, timeout=60):
    return subprocess.run([str(executable(package, exe)), *args], capture_output=True,
                          text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def params_of(module):
    return importlib.import_module(module).PARAMETERS


@pytest.mark.parametrize('package,exe,module,node,number', NODES, ids=IDS)
def test_help_lists_every_declared_parameter_with_its_default(package, exe, module, node,
                                                              number):
    done = run(package, exe, '--help')
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'usage: ros2 run {package} {exe}'), done.stdout[:200]
    lines = done.stdout.splitlines()
    for p in params_of(module):
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        assert any(line.split()[:3] == [p.name, 'default', repr(default).split()[0]]
                   for line in lines if line.strip()), f'{p.name} missing from --help'


@pytest.mark.parametrize('package,exe,module,node,number', NODES, ids=IDS)
def test_a_misspelt_parameter_in_a_params_file_stops_the_node(package, exe, module, node,
                                                             number, tmp_path):
    path = tmp_path / 'params.yaml'
    misspelt = number[:-1] + number[-1] * 2  # e.g. action_scalee
    path.write_text(f'{node}:\n  ros__parameters:\n    {misspelt}: 1\n')
    done = run(package, exe, '--ros-args', '--params-file', str(path))
    assert done.returncode != 0
    lines = [line for line in done.stderr.splitlines() if misspelt in line]
    assert len(lines) == 1, done.stdout + done.stderr
    assert str(path) in lines[0] and 'unknown parameter' in lines[0]
    assert number in lines[0]  # the suggestion


@pytest.mark.parametrize('package,exe,module,node,number', NODES, ids=IDS)
def test_a_wrong_typed_parameter_names_the_expected_type(package, exe, module, node, number):
    done = run(package, exe, '--ros-args', '-p', f'{number}:=lots')
    assert done.returncode != 0
    lines = [line for line in done.stderr.splitlines() if number in line]
    assert len(lines) == 1, done.stdout + done.stderr
    assert "(-p)" in lines[0] and ('expected a number' in lines[0]
                                   or 'expected an integer' in lines[0])
    assert 'Traceback' not in done.stderr


def test_a_section_for_another_node_is_not_checked_against_this_one(tmp_path):
    # One params file for the whole graph: each node checks its own section and /**.
    path = tmp_path / 'graph.yaml'
    path.write_text('sim:\n  ros__parameters:\n    max_steps: 7\n'
                    'sct_engine:\n  ros__parameters:\n    step_period: 1\n'
                    '/**:\n  ros__parameters:\n    use_sim_time: 3\n')
    done = run('sct_core', 'sct_engine', '--ros-args', '--params-file', str(path))
    assert done.returncode != 0
    assert 'use_sim_time' in done.stderr and 'max_steps' not in done.stderr


@pytest.mark.ros
def test_ros2_param_set_is_checked_the_same_way(ros_node):
    engine = ros_node('sct_core', 'sct_engine')
    rclpy.init()
    try:
        from rclpy.parameter_client import AsyncParameterClient
        node = rclpy.create_node('param_setter')
        client = AsyncParameterClient(node, 'sct_engine')
        wait_for(lambda: client.services_are_ready(), 20, what='the engine parameter services')

        def set_one(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            rclpy.spin_until_future_complete(node, future, timeout_sec=10)
            return future.result().results[0]

        wrong = set_one('max_steps', 'many')
        assert not wrong.successful and 'expected an integer' in wrong.reason
        later = set_one('max_steps', 5)
        assert not later.successful and 'start-up' in later.reason
        future = client.get_parameters(['max_steps'])
        rclpy.spin_until_future_complete(node, future, timeout_sec=10)
        assert future.result().values[0].integer_value == 0
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    time.sleep(0.1)
    assert engine.alive(), engine.output()
