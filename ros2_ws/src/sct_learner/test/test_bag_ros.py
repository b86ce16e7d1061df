"""The installed record / replay / analyze commands with real rclpy nodes over DDS.

A publisher node in this test process sends a synthetic but graph-shaped message stream
(sct_learner.bags.synthetic: SctAction, PoseStamped target, RobotState, SctStatus per step,
EpisodeOutcome per episode) as rclpy messages; the recorder runs as its own process.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rlsct_testing import executable, wait_for

from sct_learner.bags import (GRAPH_TOPICS, default_typestore, episode_table_from_bag,
                              is_complete, iter_decoded, iter_messages, open_bag, topic_counts)
from sct_learner.bags.typestore import bag_converter
from sct_learner.bags.record_node import message_class
from sct_learner.bags.synthetic import SyntheticParams, synthetic_run, to_cdr, write_stream

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_bag_library import assert_msg_equal, expected_log, older_status_store  # noqa: E402,E501

pytestmark = pytest.mark.ros

FIXTURE = Path(__file__).resolve().parents[4] / 'tests' / 'fixtures' / 'bags' / 'tiny_run'
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)


@pytest.fixture
def ros():
    """A node in this process on its own rclpy context, with an executor."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bag_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)


def graph_publishers(node):
    return {t: node.create_publisher(message_class(ty), t, QOS) for t, ty in GRAPH_TOPICS.items()}


def wait_matched(pubs, timeout=30.0):
    wait_for(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), timeout,
             what='the recorder to subscribe to every graph topic')


def publish(pubs, messages, pause=0.0):
    """Publish stream messages as rclpy messages (rclpy serializes them itself)."""
    for m in messages:
        pubs[m.topic].publish(deserialize_message(to_cdr(m), message_class(m.msgtype)))
        if pause:
            time.sleep(pause)


def wait_acked(pubs):
    for pub in pubs.values():
        assert pub.wait_for_all_acked(Duration(seconds=20))


def stream(episodes, max_steps, seed):
    return list(synthetic_run(np.random.default_rng(seed),
                              SyntheticParams(episodes=episodes, max_steps=max_steps)))


@pytest.mark.parametrize('kind', ['events', 'single'])
def test_record_counts_and_values_match_what_was_published(ros, ros_node, tmp_path, kind):
    node, executor = ros
    bag = tmp_path / 'bags' / 'run_a'
    recorder = ros_node('sct_learner', 'record', '--run', 'run_a', '--executor', kind,
                          '--ros-args', '-p', f'bag_dir:={tmp_path / "bags"}',
                          '-p', 'topics:=[/extra/chatter]', '-p', 'discovery_period:=0.2',
                          '-p', 'condition:=sct-shaped')
    pubs = graph_publishers(node)
    from std_msgs.msg import String
    chatter = node.create_publisher(String, '/extra/chatter', QOS)
    wait_matched(pubs)
    wait_for(lambda: chatter.get_subscription_count() >= 1, 30,
             what='the recorder to find the topic named by its parameter')
    messages = stream(episodes=6, max_steps=25, seed=21)
    publish(pubs, messages)
    for i in range(5):
        chatter.publish(String(data=f'hello {i}'))
    wait_acked(pubs)
    assert chatter.wait_for_all_acked(Duration(seconds=20))
    assert recorder.stop() == 0, recorder.output()
    assert is_complete(bag)
    sent = {}
    for m in messages:
        sent[m.topic] = sent.get(m.topic, 0) + 1
    sent['/extra/chatter'] = 5
    assert topic_counts(bag) == sent
    decoded = {}
    for topic, _, msg in iter_decoded(bag):
        decoded.setdefault(topic, []).append(msg)
    for topic in GRAPH_TOPICS:
        published = [m.msg for m in messages if m.topic == topic]
        for a, b in zip(published, decoded[topic]):
            assert_msg_equal(a, b, topic)
    assert [m.data for m in decoded['/extra/chatter']] == [f'hello {i}' for i in range(5)]
    from sct_learner.bags.reader import bag_metadata
    assert bag_metadata(bag)['custom_data']['rlsct.condition'] == 'sct-shaped'


def test_sigkill_leaves_a_bag_with_the_completed_episodes(ros, ros_node, tmp_path):
    node, executor = ros
    bag = tmp_path / 'killed'
    recorder = ros_node('sct_learner', 'record', '-o', str(bag), '--ros-args', '-p',
                        'flush_period:=0.2')
    pubs = graph_publishers(node)
    wait_matched(pubs)
    messages = stream(episodes=5, max_steps=30, seed=8)
    end_of_3 = max(i for i, m in enumerate(messages)
                   if m.topic == '/sct/episode_outcome' and m.episode == 3)
    publish(pubs, messages[:end_of_3 + 1])
    wait_acked(pubs)
    # The completed episodes become durable while the recorder runs (read from the live bag).
    wait_for(lambda: len(list(iter_messages(bag, ['/sct/episode_outcome']))) == 3, 20,
             what="three episodes' outcomes in the live bag")
    publish(pubs, messages[end_of_3 + 1:end_of_3 + 60])
    os.killpg(recorder.proc.pid, signal.SIGKILL)
    recorder.proc.wait(10)
    assert recorder.proc.returncode == -signal.SIGKILL
    assert not is_complete(bag)
    table = episode_table_from_bag(bag)
    log = expected_log(messages[:end_of_3 + 1])
    assert [(r.episode, r.outcome, r.length, r.ret) for r in table[:3]] == [
        (row['episode'], row['outcome'], row['length'], pytest.approx(row['return']))
        for row in log]
    # Every message of the three episodes is there, in order on its topic, with its values
    # (DDS keeps the order per topic, not across topics published back to back).
    kept = list(iter_decoded(bag))
    assert len(kept) >= end_of_3 + 1
    for topic in GRAPH_TOPICS:
        sent = [m.msg for m in messages[:end_of_3 + 1] if m.topic == topic]
        got = [msg for t, _, msg in kept if t == topic]
        assert len(got) >= len(sent)
        for a, b in zip(sent, got):
            assert_msg_equal(a, b, topic)
    # analyze repairs it in place into a complete bag.
    done = subprocess.run([str(executable('sct_learner', 'analyze')), str(bag), '--repair',
                           '--no-plot', '-o', str(tmp_path / 'analysis')],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'repaired' in done.stdout
    assert is_complete(bag)
    assert len(list(iter_messages(bag))) == len(kept)


def test_the_recorder_confirms_an_episode_end_once_it_is_in_the_file(ros, ros_node, tmp_path):
    # A flush period far longer than the test: only the flush at the terminal status can put
    # the episode's end into the file before the confirmation.
    from std_msgs.msg import UInt32
    from sct_learner.bags.typestore import EPISODE_SAVED_TOPIC
    node, executor = ros
    bag = tmp_path / 'confirmed'
    ros_node('sct_learner', 'record', '-o', str(bag), '--ros-args', '-p', 'flush_period:=600.0')
    confirmed, in_file = [], {}

    def on_saved(msg):
        # What the file holds at the moment of the confirmation.
        confirmed.append(msg.data)
        in_file[msg.data] = [(m.episode, m.step, m.terminated or m.truncated)
                             for _, _, m in iter_decoded(bag, ['/sct/status'])]
    node.create_subscription(UInt32, EPISODE_SAVED_TOPIC, on_saved, QOS)
    pubs = graph_publishers(node)
    wait_matched(pubs)
    wait_for(lambda: node.count_publishers(EPISODE_SAVED_TOPIC) == 1, 30,
             what='the recorder to offer its confirmations')
    messages = stream(episodes=2, max_steps=12, seed=4)
    # Up to the terminal status of episode 1, not its outcome (whose arrival flushes too).
    end = next(i for i, m in enumerate(messages) if m.topic == '/sct/status' and m.episode == 1
               and (m.msg.terminated or m.msg.truncated))
    publish(pubs, messages[:end + 1])
    deadline = time.monotonic() + 20
    while not confirmed and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    assert confirmed == [1]
    statuses = [m.msg for m in messages[:end + 1] if m.topic == '/sct/status']
    assert in_file[1] == [(m.episode, m.step, m.terminated or m.truncated) for m in statuses]
    assert in_file[1][-1][2]
    publish(pubs, messages[end + 1:])
    deadline = time.monotonic() + 20
    while len(confirmed) < 2 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    assert confirmed == [1, 2]


@pytest.mark.parametrize('options,topics,offset', [
    ((), tuple(GRAPH_TOPICS), 0.0),
    (('--rate', '3', '--topics', '/sct/status', '/sct/episode_outcome', '--start-offset',
      '0.4'), ('/sct/status', '/sct/episode_outcome'), 0.4),
], ids=['all', 'filtered'])
def test_replay_fixture_bag_in_order(ros, ros_node, options, topics, offset):
    node, executor = ros
    assert is_complete(FIXTURE)
    recorded = list(iter_messages(FIXTURE))
    start = recorded[0].stamp_ns + int(offset * 1e9)
    # The fixture was recorded before SctAction had its source field and SctStatus its
    # robot_spill: replay sends those converted to the installed types, the rest as recorded.
    with open_bag(FIXTURE) as reader:
        converters = {c.topic: bag_converter(default_typestore(), c.msgtype, c.msgdef.data)
                      for c in reader.connections}
    assert {t: c[1] for t, c in converters.items() if c is not None} == {
        '/sct/action': ('source',), '/sct/status': ('robot_spill',)}
    expected = [(m.topic, converters[m.topic][0](m.data) if converters[m.topic] else m.data)
                for m in recorded if m.topic in topics and m.stamp_ns >= start]
    if options:
        assert 0 < len(expected) < len(recorded)
    received, clock = [], []
    subs = [node.create_subscription(message_class(GRAPH_TOPICS[t]), t,
                                     lambda data, t=t: received.append((t, data)), QOS,
                                     raw=True) for t in GRAPH_TOPICS]
    from rosgraph_msgs.msg import Clock
    subs.append(node.create_subscription(
        Clock, '/clock', lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), QOS))
    replay = ros_node('sct_learner', 'replay', str(FIXTURE), '--wait-subscribers', '1',
                      *options)
    deadline = time.monotonic() + 60
    while len(received) < len(expected) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    wait_for(lambda: not replay.alive(), 30, what='replay to finish')
    executor.spin_once(timeout_sec=0.2)
    assert replay.proc.returncode == 0, replay.output()
    for topic in GRAPH_TOPICS:
        got = [d for t, d in received if t == topic]
        want = [d for t, d in expected if t == topic]
        if converters[topic]:  # DDS pads the converted message's CDR to whole words
            cls = message_class(GRAPH_TOPICS[topic])
            got = [deserialize_message(d, cls) for d in got]
            want = [deserialize_message(d, cls) for d in want]
        assert got == want, topic
    assert len(received) == len(expected)
    # /clock: the recorded time of each replayed message, in order.
    wait_for(lambda: executor.spin_once(timeout_sec=0.05) or len(clock) >= len(expected), 10,
             what='/clock')
    assert clock == [m.stamp_ns for m in recorded if m.topic in topics and m.stamp_ns >= start]
    del subs


def test_replay_converts_a_topic_recorded_with_another_definition(ros, ros_node, tmp_path):
    # A bag of an sct_msgs whose SctStatus lacked messages_dropped: replay sends the
    # installed SctStatus (the field zero), which the nodes of this version can read.
    node, executor = ros
    messages = stream(episodes=2, max_steps=6, seed=8)
    bag = write_stream(tmp_path / 'old', messages, older_status_store())
    sent = [m.msg for m in messages if m.topic == '/sct/status']
    received = []
    sub = node.create_subscription(message_class(GRAPH_TOPICS['/sct/status']), '/sct/status',
                                   received.append, QOS)
    replay = ros_node('sct_learner', 'replay', str(bag), '--wait-subscribers', '1',
                      '--rate', '5', '--topics', '/sct/status')
    deadline = time.monotonic() + 60
    while len(received) < len(sent) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    wait_for(lambda: not replay.alive(), 30, what='replay to finish')
    assert replay.proc.returncode == 0, replay.output()
    assert 'recorded with another definition of sct_msgs/msg/SctStatus' in replay.output()
    assert 'messages_dropped' in replay.output()
    assert [(m.episode, m.step, m.outcome, m.reward, m.state) for m in received] == [
        (m.episode, m.step, m.outcome, m.reward, m.state) for m in sent]
    assert [list(m.observation) for m in received] == [list(m.observation) for m in sent]
    assert all(m.messages_dropped == 0 for m in received)
    del sub


def test_analyze_on_a_recorded_run_reproduces_the_episode_log(ros, ros_node, tmp_path):
    node, executor = ros
    bag = tmp_path / 'run_b'
    recorder = ros_node('sct_learner', 'record', '-o', str(bag))
    pubs = graph_publishers(node)
    wait_matched(pubs)
    messages = stream(episodes=12, max_steps=20, seed=33)
    publish(pubs, messages)
    wait_acked(pubs)
    assert recorder.stop() == 0, recorder.output()
    log = tmp_path / 'episodes.jsonl'
    log.write_text(''.join(json.dumps(row) + '\n' for row in expected_log(messages)))
    out = tmp_path / 'analysis'
    done = subprocess.run([str(executable('sct_learner', 'analyze')), str(bag), '-o', str(out),
                           '--compare', str(log)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = [json.loads(line) for line in (out / 'run_b.episodes.jsonl').read_text().splitlines()]
    assert [r['outcome'] for r in rows] == [r['outcome'] for r in expected_log(messages)]
    assert (out / 'learning_curves.png').is_file()
