"""Real-time mode: the sim on the wall clock standing in for the real robot, started by bringup.

    bringup --feedback operator --sim-mode realtime -- --episodes 2

The test plays the person at the robot: it judges each episode a few seconds after it ended,
while the sim keeps streaming its final state.  Real time is the paper's timing: at most 150
steps an episode, one RL step per 0.1 s, each step moving the tool to its target as a
lock-step step does; the engine stays quiet while an episode waits for its judgment, and the
learner says why the episode ended.
"""
import json
import re
import subprocess
import threading
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rlsct_testing import Spinner, executable, wait_for
from sct_msgs.msg import EpisodeOutcome, SctStatus

pytestmark = pytest.mark.ros

EPISODES = 2
STEP_PERIOD = 0.1
MAX_STEPS = 150
JUDGE_AFTER = 2.5   # s an ended episode waits for its judgment (the engine throttles at 1 s)


class Person:
    """Watches /sct/status and judges ended episodes on /sct/episode_outcome, as the operator
    node does for a person."""

    def __init__(self):
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('person_at_the_robot', context=self.ctx)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.ended = {}   # episode -> steps
        self.node.create_subscription(SctStatus, '/sct/status', self._on_status, qos)
        self.pub = self.node.create_publisher(EpisodeOutcome, '/sct/episode_outcome', qos)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def _on_status(self, msg):
        if msg.terminated or msg.truncated:
            with self.lock:
                self.ended.setdefault(msg.episode, msg.step + 1)

    def judge(self, episode, steps):
        self.pub.publish(EpisodeOutcome(episode=episode, outcome=EpisodeOutcome.OUTCOME_FAILURE,
                                        source='operator', note='test', steps=steps))

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def statuses_and_targets(bag):
    """Per episode, its statuses in step order and, for each, the target of its step (in the
    mug-tip frame) and the status stamp (s)."""
    from sct_learner.bags import iter_decoded
    targets, actions, statuses, mug = [], [], {}, {}
    for topic, _, m in iter_decoded(bag, ['/sct/action', '/sct/status', '/robot/target_pose',
                                          '/robot/state']):
        if topic == '/robot/target_pose':
            p = m.pose.position
            targets.append(np.array([p.x, p.y, p.z]))
        elif topic == '/sct/action':
            actions.append((m.episode, m.step))
        elif topic == '/sct/status':
            statuses[(m.episode, m.step)] = m
        elif m.episode not in mug and m.object_names:
            q = m.object_poses[list(m.object_names).index('mug_tip')]
            mug[m.episode] = pin.XYZQUATToSE3(np.array(
                [q.position.x, q.position.y, q.position.z, q.orientation.x, q.orientation.y,
                 q.orientation.z, q.orientation.w]))
    # The engine publishes one target per accepted action, in order.
    target_of = dict(zip(actions, targets))
    episodes = {}
    for (episode, step), s in sorted(statuses.items()):
        episodes.setdefault(episode, []).append(
            (step, s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec,
             np.array(s.observation[:3]), mug[episode].actInv(target_of[(episode, step)])))
    return episodes


@pytest.mark.flaky(reruns=2)   # the step period is wall-clock time on a shared machine
def test_realtime_bringup_has_the_papers_timing_and_waits_quietly_for_the_operator(tmp_path):
    runs, bags = tmp_path / 'runs', tmp_path / 'bags'
    log = open(tmp_path / 'bringup.log', 'w+')
    bringup = subprocess.Popen(
        [str(executable('sct_learner', 'bringup')), '--run', 'rt', '--seed', '0',
         '--runs-dir', str(runs), '--bags-dir', str(bags), '--sim-mode', 'realtime',
         '--feedback', 'operator', '--', '--episodes', str(EPISODES), '--no-progress'],
        stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path, start_new_session=True)
    person = Person()
    try:
        for episode in range(1, EPISODES + 1):
            wait_for(lambda: episode in person.ended or bringup.poll() is not None, 120,
                     what=f'the end of episode {episode}')
            assert bringup.poll() is None, 'bringup exited before the episodes were judged'
            time.sleep(JUDGE_AFTER)     # the sim streams its final state meanwhile
            assert bringup.poll() is None   # the learner waits, never guesses
            person.judge(episode, person.ended[episode])
        code = bringup.wait(90)
    finally:
        person.close()
        if bringup.poll() is None:
            bringup.kill()
            bringup.wait(10)
        log.seek(0)
        console = log.read()
        print('--- bringup ---\n' + console[-6000:])
    assert code == 0
    # The console shows warnings and errors; each node's full log is in the run's folder.
    out = console + ''.join(f'[{path.stem}] ' + line for path in sorted(
        (runs / 'rt' / 'logs').glob('*.log')) for line in path.read_text().splitlines(True))

    records = [json.loads(x) for x in (runs / 'rt' / 'episodes.jsonl').read_text().splitlines()]
    assert [r['episode'] for r in records] == [1, 2]
    assert [r['outcome'] for r in records] == ['failure', 'failure']   # the person's judgment
    assert all(1 <= r['length'] <= MAX_STEPS for r in records), [r['length'] for r in records]

    # Why each episode ended, in the engine's and the learner's log.
    for episode, r in zip((1, 2), records):
        assert re.search(rf"episode {episode} ended after {r['length']} steps "
                         r"\((step limit reached|the robot reported \w+)\); waiting for the "
                         r"operator's judgment", out), out
        assert re.search(rf"\[sct_engine\]: episode {episode} ended after {r['length']} steps: "
                         rf"\w+ \((step limit {MAX_STEPS} of sct_engine|robot: .+)\)", out), out
    # The final state streamed while the episodes waited is expected: no warning about it.
    engine_warnings = [x for x in console.splitlines()
                       if x.startswith('[engine]') and ('[WARN]' in x or '[ERROR]' in x)]
    assert not engine_warnings, '\n'.join(engine_warnings)

    episodes = statuses_and_targets(bags / 'rt')
    assert sorted(episodes) == [1, 2]
    assert [len(steps) for steps in episodes.values()] == [r['length'] for r in records]
    # One RL step per 0.1 s of wall-clock time (status to status within an episode).
    periods = np.concatenate([np.diff([t for _, t, _, _ in steps]) for steps in episodes.values()])
    print(f'steps per episode {[len(steps) for steps in episodes.values()]}, mean step period '
          f'{periods.mean():.4f} s (min {periods.min():.3f}, max {periods.max():.3f})')
    assert abs(periods.mean() - STEP_PERIOD) <= 0.1 * STEP_PERIOD, \
        f'mean step period {periods.mean():.4f} s over {len(periods)} steps'
    # Each step brings the tool most of the way to its target, as a lock-step step does
    # (about 90 %: the servos lag); stepping at the state rate moved it about 10 %.
    ratios = []
    for steps in episodes.values():
        for (_, _, before, _), (_, _, after, target) in zip(steps, steps[1:]):
            wanted = np.linalg.norm(target - before)
            if wanted > 0.005:
                ratios.append(np.linalg.norm(after - before) / wanted)
    print(f'median share of the way to the target per step {np.median(ratios):.2f}')
    assert len(ratios) >= 10 and np.median(ratios) > 0.7, \
        f'median share of the way to the target per step {np.median(ratios):.2f}'
