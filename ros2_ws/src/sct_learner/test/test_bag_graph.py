"""Recording the real graph: sct_engine + sim (lock-step) + recorder, driven by a scripted client
and by the learner itself."""
import collections
import json
import subprocess

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rlsct_testing import executable, wait_for

from sct_learner.bags import GRAPH_TOPICS, episode_table_from_bag, is_complete, iter_decoded

pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)


def start_graph(ros_node, bag, max_steps=40):
    engine = ros_node('sct_core', 'sct_engine', '--ros-args', '-p', 'template:=pouring',
                        '-p', 'condition:=sct-shaped', '-p', f'max_steps:={max_steps}')
    sim = ros_node('sct_sim', 'sim', '--ros-args', '-p', 'mode:=lockstep')
    recorder = ros_node('sct_learner', 'record', '-o', str(bag))
    return engine, sim, recorder


def fields(msg):
    """Comparable plain values of an rclpy or rosbags message (recursively)."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return {k: fields(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if hasattr(msg, '__dataclass_fields__'):
        return {k: fields(getattr(msg, k)) for k in msg.__dataclass_fields__
                if not k.isupper() and k != '__msgtype__'}
    if isinstance(msg, (list, tuple)) or hasattr(msg, 'tolist'):
        items = msg.tolist() if hasattr(msg, 'tolist') else list(msg)
        return [fields(x) for x in items]
    return msg


def test_recording_the_real_graph_keeps_every_message(ros_node, tmp_path):
    from sct_msgs.msg import SctAction, SctStatus
    from sct_msgs.srv import ResetEpisode

    bag = tmp_path / 'graph_run'
    engine, sim, recorder = start_graph(ros_node, bag)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('scripted_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    statuses = {}
    node.create_subscription(SctStatus, '/sct/status',
                             lambda m: statuses.setdefault((m.episode, m.step), m), QOS)
    actions_pub = node.create_publisher(SctAction, '/sct/action', QOS)
    reset = node.create_client(ResetEpisode, '/sct/reset_episode')
    sent, received = [], []
    rng = np.random.default_rng(4)

    def run_episode(episode, seed, steps):
        future = reset.call_async(ResetEpisode.Request(episode=episode, seed=seed))
        executor.spin_until_future_complete(future, timeout_sec=60)
        assert future.result() is not None and future.result().success
        for step in range(steps):
            action = SctAction(episode=episode, step=step,
                               action=[float(a) for a in rng.uniform(-1, 1, 3)])
            action.header.stamp = node.get_clock().now().to_msg()
            actions_pub.publish(action)
            yield action
            key = (episode, step)
            wait_for(lambda: executor.spin_once(timeout_sec=0.02) or key in statuses, 30,
                     interval=0, what=f'the status of episode {episode} step {step}')
            yield statuses[key]
            if statuses[key].terminated or statuses[key].truncated:
                return

    try:
        assert reset.wait_for_service(timeout_sec=60)
        # Warm-up episodes (ids from 100) until one's action, state and status are in the live
        # bag: then this client's, the sim's and the engine's publishers have matched the
        # recorder (on a loaded machine the client's can match seconds after the others, and
        # the recorder may create the bag only after the first warm-up episode).
        for warm_up in range(100, 130):
            list(run_episode(warm_up, 1, 1))
            try:
                wait_for(lambda: bag.exists() and len({t for t, _, m in iter_decoded(
                    bag, ['/sct/action', '/robot/state', '/sct/status']) if m.episode >= 100})
                    == 3, 2.0, interval=0.2, what='a warm-up episode in the bag')
                break
            except AssertionError:
                continue
        else:
            pytest.fail('the recorder never received the sim and engine messages')
        for episode, seed in ((1, 3), (2, 4)):
            for i, msg in enumerate(run_episode(episode, seed, 40)):
                (sent if i % 2 == 0 else received).append(msg)
        # The sim's last states and judgments are on their way; then stop the recorder.
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert recorder.stop() == 0
    assert is_complete(bag)
    recorded = {t: [] for t in GRAPH_TOPICS}
    for topic, _, msg in iter_decoded(bag):
        if topic != '/robot/target_pose' and msg.episode in (1, 2):
            recorded[topic].append(msg)
    targets = {(m.header.stamp.sec, m.header.stamp.nanosec)
               for _, _, m in iter_decoded(bag, ['/robot/target_pose'])}
    # Every action sent and every status received, in order and with their values.
    assert [fields(m) for m in recorded['/sct/action']] == [fields(m) for m in sent]
    assert [fields(m) for m in recorded['/sct/status']] == [fields(m) for m in received]
    # The robot state that answered each step is there (plus the reset states).
    state_steps = {(m.episode, m.step) for m in recorded['/robot/state']}
    assert {(s.episode, s.step + 1) for s in received} <= state_steps
    assert {(1, 0), (2, 0)} <= state_steps
    # ... and the target each of those states answered.
    answered = {(m.target_stamp.sec, m.target_stamp.nanosec) for m in recorded['/robot/state']
                if m.step > 0}
    assert len(answered) == len(received) and answered <= targets
    # The table from the bag is what the client saw.
    table = [r for r in episode_table_from_bag(bag) if r.episode in (1, 2)]
    assert [r.episode for r in table] == [1, 2]
    for record in table:
        mine = [s for s in received if s.episode == record.episode]
        assert record.length == len(mine)
        assert record.ret == pytest.approx(sum(s.reward for s in mine), abs=0)


def test_analyze_agrees_with_the_learners_episode_log(ros_node, tmp_path):
    bag = tmp_path / 'bags' / 'learned'
    _, _, recorder = start_graph(ros_node, bag, max_steps=15)
    # The engine's and the sim's publishers have met the recorder before the learner starts
    # (the table is built from their messages).
    for topic in ('/robot/target_pose', '/robot/state', '/sct/status'):
        wait_for(lambda: f'{topic}: 1 publisher(s) matched' in
                 recorder.output(), 60, what=f'the recorder to match {topic}')
    runs = tmp_path / 'runs'
    done = subprocess.run(
        [str(executable('sct_learner', 'train')), '--runs-dir', str(runs), '--run', 'learned',
         '--episodes', '3', '--seed', '2', '--no-progress', '--learning-starts', '60',
         '--ros-args', '-p', 'sac.buffer_size:=20000', '-p', 'tensorboard:=false',
         '-p', 'step_timeout:=20.0'], capture_output=True, text=True, timeout=420)
    assert done.returncode == 0, done.stdout + done.stderr
    assert recorder.stop() == 0
    log = runs / 'learned' / 'episodes.jsonl'
    out = tmp_path / 'analysis'
    done = subprocess.run([str(executable('sct_learner', 'analyze')), str(bag), '-o', str(out),
                           '--compare', str(log)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = [json.loads(x) for x in (out / 'learned.episodes.jsonl').read_text().splitlines()]
    logged = [json.loads(x) for x in log.read_text().splitlines()]
    assert [(r['episode'], r['outcome']) for r in rows] == \
        [(r['episode'], r['outcome']) for r in logged]
    # The learner waited for the recorder: every action of every episode is in the bag, the
    # first ones of episode 1 included.
    actions = collections.Counter(m.episode for _, _, m in iter_decoded(bag, ['/sct/action']))
    assert [actions[r['episode']] for r in logged] == [r['length'] for r in logged]
