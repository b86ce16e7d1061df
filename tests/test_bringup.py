"""bringup as a user runs it: the nodes and parameters of sct_learner.graph, a quiet console
with the node logs in the run's folder, a clean Ctrl-C, and a dying node reported."""
import os
import pathlib
import signal
import subprocess
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rlsct_testing import child_processes, executable, finish, start_bringup, wait_for

pytestmark = pytest.mark.ros

# ROS node name of each graph label.
NODE_NAMES = {'engine': 'sct_engine', 'sim': 'sim', 'record': 'sct_recorder'}


def arguments(child):
    """(pid, the arguments of the learner) for the learner's process, (pid, None) otherwise.
    The executable is a Python script: its command line is python, the script, the arguments."""
    pid, cmd = child
    for i, part in enumerate(cmd[:2]):
        if part.endswith('/lib/sct_learner/train'):
            return pid, cmd[i + 1:]
    return pid, None


def parameters(node_name, names):
    """Values of a running node's parameters, over its get_parameters service."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bringup_test_probe', context=ctx)
    try:
        client = node.create_client(GetParameters, f'/{node_name}/get_parameters')
        assert client.wait_for_service(timeout_sec=20), node_name
        future = client.call_async(GetParameters.Request(names=list(names)))
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=20)
        executor.shutdown()
        assert future.done(), f'{node_name} did not answer get_parameters'
        return dict(zip(names, (parameter_value_to_python(v) for v in future.result().values)))
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.fixture(scope='module')
def quiet_run(tmp_path_factory):
    """One short run (2 episodes) of bringup, with what its live nodes reported while running:
    the parameters of engine, sim and recorder, and the learner's command line."""
    from sct_learner.graph import GraphOptions, graph_nodes
    tmp_path = tmp_path_factory.mktemp('quiet')
    proc, log = start_bringup(tmp_path, '--run', 'quiet', '--seed', '4', '--episodes', '2',
                              '--sim-mode', 'lockstep')
    seen = {}
    try:
        # As soon as the learner's process exists (it still imports torch and builds SAC):
        # its command line first, then the other nodes' parameters, before a 2-episode run
        # can be over (waiting for its run folder first left too little time on a fast graph).
        def learner_args():
            return [args for _, args in map(arguments, child_processes(proc.pid)) if args is not None]
        wait_for(lambda: learner_args() or proc.poll() is not None, 90,
                 what='the learner process')
        seen['train'] = learner_args()
        specs = graph_nodes(GraphOptions(run='quiet', seed=4, episodes=2,
                                         runs_dir=str(tmp_path / 'runs'),
                                         bags_dir=str(tmp_path / 'bags')))
        for spec in specs[:-1]:
            seen[spec.label] = parameters(NODE_NAMES[spec.label], spec.parameters)
    finally:
        code, console = finish(proc, log, 240)
    return {'tmp': tmp_path, 'code': code, 'console': console, 'seen': seen, 'specs': specs}


def test_bringup_starts_the_shared_graph_and_keeps_the_console_quiet(quiet_run):
    tmp_path, code, console = quiet_run['tmp'], quiet_run['code'], quiet_run['console']
    *nodes, train = quiet_run['specs']
    seen = quiet_run['seen']
    for spec in nodes:          # the live nodes run with the parameters of the description
        assert seen[spec.label] == spec.parameters, spec.label
    assert len(seen['train']) == 1 and seen['train'][0][:len(train.arguments)] == \
        list(train.arguments)
    assert code == 0
    assert not any('[INFO]' in line for line in console.splitlines()), 'INFO lines on the console'
    assert 'sct-shaped 2/2 episodes' in console and 'success ' in console and 'steps/s' in console
    run = tmp_path / 'runs' / 'quiet'
    logs = {p.stem: p.read_text() for p in (run / 'logs').glob('*.log')}
    assert set(logs) == {'bringup', 'engine', 'sim', 'record', 'train'}
    assert 'episode 2:' in logs['train'] and '[INFO]' in logs['engine']
    # The recorder got the condition and recorded the scene in 3-D with the graph's topics.
    from sct_learner.bags import topic_counts
    from sct_learner.bags.reader import bag_metadata
    bag = tmp_path / 'bags' / 'quiet'
    counts = topic_counts(bag)
    assert counts['/scene/markers'] >= counts['/sct/status'] > 0
    assert bag_metadata(bag)['custom_data']['rlsct.condition'] == 'sct-shaped'
    tail = '\n'.join(console.strip().splitlines()[-6:])
    assert f'run         {run}/' in tail and f'{tmp_path / "bags" / "quiet"}' in tail
    assert f'plots       {run / "learning_curves.png"}' in tail and f'{run / "logs"}' in tail


def test_ctrl_c_stops_every_node_cleanly_and_says_how_to_resume(tmp_path):
    proc, log = start_bringup(tmp_path, '--run', 'stopped', '--episodes', '50')
    episodes = tmp_path / 'runs/stopped/episodes.jsonl'
    try:
        wait_for(lambda: (episodes.exists() and episodes.read_text().count('\n') >= 1)
                 or proc.poll() is not None, 180, what='the first episode')
        nodes = child_processes(proc.pid)
        assert len(nodes) == 4, nodes
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
    finally:
        code, console = finish(proc, log, 90)
    assert code == 0
    assert time.monotonic() - t0 < 60
    assert all(not pathlib.Path(f'/proc/{pid}').exists() for pid, _ in nodes)
    assert 'continue the run with `ros2 run sct_learner bringup --resume stopped' in console
    run = tmp_path / 'runs' / 'stopped'
    assert (run / 'checkpoints' / 'model.zip').is_file()
    train_log = (run / 'logs' / 'train.log').read_text()
    assert train_log.strip().splitlines()[-1].endswith(
        'interrupted; the run was checkpointed; continue it with --resume stopped')
    everything = console + ''.join(p.read_text() for p in (run / 'logs').glob('*.log'))
    for bad in ('Traceback', 'Failed to publish', 'context is invalid', 'exited with code'):
        assert bad not in everything, bad


def test_a_dying_learner_is_reported_and_the_graph_stopped(tmp_path):
    proc, log = start_bringup(tmp_path, '--run', 'dies', '--episodes', '50', '--record', 'false')
    episodes = tmp_path / 'runs/dies/episodes.jsonl'
    try:
        wait_for(lambda: episodes.exists() or proc.poll() is not None, 180,
                 what='the learner to run')
        nodes = child_processes(proc.pid)
        learner = [pid for pid, args in map(arguments, nodes) if args is not None]
        assert len(nodes) == 3 and len(learner) == 1, nodes
        os.kill(learner[0], signal.SIGKILL)
    finally:
        code, console = finish(proc, log, 60)
    assert code == 1
    assert f'bringup: train was killed by SIGKILL; its log: {tmp_path}/runs/dies/logs/train.log' \
        in console
    assert 'Traceback' not in console
    assert all(not pathlib.Path(f'/proc/{pid}').exists() for pid, _ in nodes)


def test_render_shows_a_trained_policy_and_a_recorded_episode(quiet_run, tmp_path):
    """render --model (a deterministic rollout) and render --bag (the recorded joint states)
    on the short run of the graph; both renders run at once."""
    assert quiet_run['code'] == 0
    run, bag = quiet_run['tmp'] / 'runs/quiet', quiet_run['tmp'] / 'bags/quiet'
    render = str(executable('sct_learner', 'render'))
    small = ['--width', '64', '--height', '48']
    model_out, bag_out = tmp_path / 'model-frames', tmp_path / 'bag-frames'
    renders = [subprocess.Popen([render, '--model', str(run), '--every',
                                 '20', *small, '--out', str(model_out), '--gif'],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
               subprocess.Popen([render, '--bag', str(bag), '--episode',
                                 '1', '--every', '10', *small, '--out', str(bag_out)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)]
    outputs = [r.communicate(timeout=240)[0] for r in renders]
    assert [r.returncode for r in renders] == [0, 0], '\n'.join(outputs)

    line = outputs[0].splitlines()[0]
    assert 'scene of episode 3' in line       # the scene after the run's last episode
    steps = int(line.split(' after ')[1].split()[0])
    # A frame after the reset, one per step (a step is 10 ticks: every 20 ticks is more than a
    # step, so each step ends with one) and 2 while the balls settle (half a second).
    assert len(list(model_out.glob('frame_*.png'))) == 1 + steps + 2
    assert (model_out / 'episode.gif').stat().st_size > 0

    from sct_learner.render_run import recorded_motion
    times, positions, _ = recorded_motion(bag, 1)
    assert positions.shape == (len(times), 7)
    assert f'{len(times)} recorded states over {times[-1] - times[0]:.1f} s' in outputs[1]
    # One frame at the start, one per 10 ticks (0.1 s) and one at the last state.
    ticks = round((times[-1] - times[0]) / 0.01)
    assert len(list(bag_out.glob('frame_*.png'))) == 1 + -(-ticks // 10)
    with pytest.raises(ValueError, match='episode 7 has 0 robot state'):
        recorded_motion(bag, 7)
