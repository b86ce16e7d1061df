"""The learner over the real ROS graph: same transitions as in process, a short run with
checkpoint, plot and resume, and a clear error (not a hang) when the sim dies mid-episode."""
import json
import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context

from rlsct_testing import executable

pytestmark = pytest.mark.ros


def start_graph(ros_node, condition='sct-shaped'):
    template = 'pouring' if condition.startswith('sct-') else 'none'
    engine = ros_node('sct_core', 'sct_engine', '--ros-args', '-p', f'template:={template}',
                      '-p', f'condition:={condition}')
    sim = ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep')
    return engine, sim


def assert_same_transitions(remote):
    """Two episodes of the same actions in process and through `remote`: every observation,
    reward, state and end is the same, bit for bit."""
    from sct_sim.env import InProcessBackend
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.0, 1.0, size=(25, 3))
    actions[::7] = 1.5          # out of range: clamped identically on both paths
    local = InProcessBackend('sct-shaped')
    for episode, seed in ((1, 11), (2, 12)):
        a, b = local.reset(episode, seed), remote.reset(episode, seed)
        assert np.array_equal(a.observation, b.observation)
        assert a.state == b.state
        for step, action in enumerate(actions):
            a = local.step(episode, step, action)
            b = remote.step(episode, step, action)
            assert np.array_equal(a.observation, b.observation), f'step {step}'
            assert a.reward == b.reward and a.state == b.state, f'step {step}'
            assert (a.terminated, a.truncated, a.outcome) == \
                (b.terminated, b.truncated, b.outcome), f'step {step}'
            assert a.reward_terms == pytest.approx(b.reward_terms, abs=0)
            if a.terminated or a.truncated:
                break


def test_graph_and_in_process_backends_give_identical_transitions(ros_node):
    from sct_learner.graph_backend import GraphBackend

    start_graph(ros_node)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('identity_learner', context=ctx)
    try:
        remote = GraphBackend(node, 3, step_timeout=20.0)
        remote.wait_for_graph(60)
        assert_same_transitions(remote)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_engine_and_sim_hosted_by_the_learner_give_identical_transitions():
    """train --compose: the engine's and the sim's nodes on the learner's executor, with the
    parameters bringup gives their processes, step the same transitions as in process; the
    graph sees them as the nodes they are."""
    from sct_learner.graph import GraphOptions
    from sct_learner.graph_backend import GraphBackend
    from sct_learner.hosted import host_robot_side

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('hosting_learner', context=ctx)
    remote = GraphBackend(node, 3, step_timeout=20.0, recorder='')
    hosted = None
    try:
        hosted = host_robot_side(GraphOptions(seed=5), ctx, remote.executor)
        assert sorted(n.get_name() for n in hosted.nodes) == ['sct_engine', 'sim']
        remote.wait_for_graph(60)
        assert_same_transitions(remote)
        sim = next(n for n in hosted.nodes if n.get_name() == 'sim')
        # The spec's parameters, not the defaults of its executable (seed -1).
        assert sim.get_parameter('seed').value == 5
        assert {'sct_engine', 'sim', 'hosting_learner'} <= set(node.get_node_names())
    finally:
        remote.close()
        if hosted is not None:
            hosted.close()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def run_train(tmp_path, *args, params=(), timeout=420):
    argv = [str(executable('sct_learner', 'train')), '--runs-dir', str(tmp_path / 'runs'),
            '--no-progress', '--learning-starts', '60', *args, '--ros-args',
            '-p', 'sac.buffer_size:=20000', '-p', 'checkpoint_every:=1',
            '-p', 'tensorboard:=false', '-p', 'step_timeout:=20.0', *params]
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout)


def test_short_training_run_checkpoints_plots_and_resumes(ros_node, tmp_path):
    start_graph(ros_node)
    first = run_train(tmp_path, '--run', 'short', '--episodes', '2', '--seed', '3')
    assert first.returncode == 0, first.stdout + first.stderr
    run = tmp_path / 'runs' / 'short'
    lines = [json.loads(x) for x in (run / 'episodes.jsonl').read_text().splitlines()]
    assert [r['episode'] for r in lines] == [1, 2]
    assert all(r['outcome'] in ('success', 'spill', 'collision', 'timeout') for r in lines)
    assert sum(r['length'] for r in lines) == lines[-1]['steps_total']
    for name in ('checkpoints/model.zip', 'checkpoints/replay_buffer.pkl',
                 'checkpoints/checkpoint.json', 'model.zip', 'learning_curves.png',
                 'config.yaml'):
        assert (run / name).is_file(), name
    steps_before = json.loads((run / 'checkpoints/checkpoint.json').read_text())['num_timesteps']

    second = run_train(tmp_path, '--resume', 'short', '--episodes', '3')
    assert second.returncode == 0, second.stdout + second.stderr
    again = [json.loads(x) for x in (run / 'episodes.jsonl').read_text().splitlines()]
    assert [r['episode'] for r in again] == [1, 2, 3]
    assert again[:2] == lines                       # nothing logged before is lost or rewritten
    assert again[2]['steps_total'] > steps_before    # the model's step counter went on
    assert again[2]['wall_time'] >= lines[-1]['wall_time']


def test_the_train_node_hosting_the_graph_learns_with_the_learner_process(tmp_path):
    """train --compose with sac.learner process: the learner hosts sct_engine and the sim (no
    other process of the graph runs), the gradient steps run in a process of their own, and
    the run logs, checkpoints and saves the learner's model."""
    from sct_learner.overlapped import ProcessOverlappedSAC
    done = run_train(tmp_path, '--run', 'proc', '--episodes', '2', '--seed', '4', '--compose',
                     params=('-p', 'sac.overlap:=true', '-p', 'sac.learner:=process'))
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'hosting sct_engine, sim in this process' in done.stdout + done.stderr
    run = tmp_path / 'runs' / 'proc'
    lines = [json.loads(x) for x in (run / 'episodes.jsonl').read_text().splitlines()]
    assert [r['episode'] for r in lines] == [1, 2]
    model = ProcessOverlappedSAC.load(run / 'model.zip')
    steps = lines[-1]['steps_total']
    assert model._n_updates == (steps - 60) // 8 * 8 > 0       # every round past learning_starts


def test_sim_killed_mid_episode_gives_a_clear_error(ros_node, tmp_path):
    engine, sim = start_graph(ros_node)
    argv = [str(executable('sct_learner', 'train')), '--runs-dir', str(tmp_path / 'runs'),
            '--run', 'killed', '--episodes', '50', '--no-progress', '--ros-args',
            '-p', 'sac.buffer_size:=20000', '-p', 'step_timeout:=3.0', '-p', 'tensorboard:=false']
    log = open(tmp_path / 'train.log', 'w+')
    proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, text=True)
    from rclpy.executors import SingleThreadedExecutor
    from sct_msgs.msg import SctStatus
    ctx = Context()
    rclpy.init(context=ctx)
    watcher = rclpy.create_node('kill_watcher', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(watcher)
    seen = []
    watcher.create_subscription(SctStatus, '/sct/status', lambda m: seen.append((m.episode, m.step)),
                                50)
    episodes = tmp_path / 'runs' / 'killed' / 'episodes.jsonl'
    try:
        # Kill the sim in the middle of the second episode (the first one has been logged).
        deadline = time.monotonic() + 240
        while not any(e >= 2 and k >= 5 for e, k in seen) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert episodes.read_text().count('\n') >= 1, 'no episode logged before the kill'
        sim.proc.send_signal(signal.SIGKILL)
        t0 = time.monotonic()
        code = proc.wait(timeout=60)
        waited = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        watcher.destroy_node()
        rclpy.shutdown(context=ctx)
    log.seek(0)
    out = log.read()
    assert code == 3, out
    assert '/robot/state went silent' in out and 'the sim or sara_bridge stopped answering' in out, out
    assert waited < 30, f'the learner took {waited:.0f} s to notice'
    # What was logged before the crash is still there, and the run can be resumed.
    assert episodes.read_text().count('\n') >= 1
    assert (tmp_path / 'runs' / 'killed' / 'checkpoints' / 'model.zip').is_file()
