"""A person drives the SCT through `teleop`: keys typed on a pty, a Joy publisher, demonstrations
recorded into a bag by `bringup --record-demos` and loaded by `train --demos`, and an
intervention in the middle of a training episode, all through the real graph."""
import json

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rlsct_testing import Spinner, Terminal, executable, finish, start_bringup, wait_for
from sct_msgs.msg import SctAction
from sensor_msgs.msg import Joy
from std_msgs.msg import Bool



pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Listener:
    """The learner's side of teleop: its commands and whether the person drives."""

    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node('teleop_listener')
        self.commands, self.engaged = [], []
        self.node.create_subscription(SctAction, '/sct/teleop/action',
                                      lambda m: self.commands.append(m), QOS)
        self.node.create_subscription(Bool, '/sct/teleop/engaged',
                                      lambda m: self.engaged.append(m.data), LATCHED)
        self.joy = self.node.create_publisher(Joy, '/joy', QOS)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def latest(self):
        return list(self.commands[-1].action) if self.commands else None

    def wait_command(self, value, timeout=10.0):
        wait_for(lambda: self.latest() is not None and np.allclose(self.latest(), value),
                 timeout, what=f'teleop command {value}, last {self.latest()}')

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()
        rclpy.shutdown()


@pytest.fixture
def listener():
    out = Listener()
    yield out
    out.close()


def test_keys_typed_on_a_terminal_drive_and_take_over(listener):
    terminal = Terminal([str(executable('sct_learner', 'teleop')), '--ros-args',
                         '-p', 'key_hold:=0.4', '-p', 'rate:=20.0'])
    try:
        terminal.wait_for('the policy drives')
        listener.wait_command([0.0, 0.0, 0.0])
        assert all(m.source == SctAction.SOURCE_PERSON for m in listener.commands)
        wait_for(lambda: listener.engaged == [False], 10, what='engaged false')
        terminal.type('d')
        listener.wait_command([0.5, 0.0, 0.0])
        listener.wait_command([0.0, 0.0, 0.0], timeout=2.0)    # let go: stops after key_hold
        terminal.type('0')
        terminal.type('f')
        listener.wait_command([0.0, 0.0, -1.0])
        terminal.wait_for('speed 1.0')
        terminal.type('t')
        terminal.wait_for('YOU DRIVE')
        wait_for(lambda: listener.engaged[-1:] == [True], 5, what='engaged true')
        terminal.type('t')
        wait_for(lambda: listener.engaged[-1:] == [False], 5, what='handed back')
        terminal.type('x')
        terminal.wait_for("key 'x' does nothing")
        terminal.type('q')
        wait_for(lambda: terminal.proc.poll() is not None, 10, what='teleop quits on q')
        assert terminal.proc.returncode == 0
    finally:
        code = terminal.stop()
        print(f'--- teleop screen (exit {code}) ---\n{terminal.text()[-2000:]}')


def test_joy_messages_map_to_the_command_and_the_button_takes_over(listener, ros_node):
    teleop = ros_node('sct_learner', 'teleop', '--ros-args', '-p', 'input:=joy',
                      '-p', 'joy_axes:=[1, 0, 3]', '-p', 'joy_scale:=[1.0, -1.0, 2.0]',
                      '-p', 'joy_takeover_button:=1', '-p', 'joy_timeout:=0.5')
    wait_for(lambda: listener.node.count_subscribers('/joy') > 0, 20, what='teleop on /joy')

    def joy(axes, buttons=(0, 0)):
        listener.joy.publish(Joy(axes=axes, buttons=list(buttons)))

    joy([0.2, 0.6, 0.0, 0.3])
    listener.wait_command([0.6, -0.2, 0.6])
    listener.wait_command([0.0, 0.0, 0.0], timeout=3.0)   # no more messages: released
    joy([0.0, 0.0, 0.0, 0.0], (0, 1))
    wait_for(lambda: listener.engaged[-1:] == [True], 5, what='engaged by the button')
    joy([0.0, 0.0, 0.0, 0.0], (0, 1))                      # still held: no toggle
    joy([0.0, 0.0, 0.0, 0.0], (0, 0))
    joy([0.0, 0.0, 0.0, 0.0], (0, 1))
    wait_for(lambda: listener.engaged[-1:] == [False], 5, what='handed back by the button')
    assert listener.engaged.count(True) == 1
    joy([0.5])                                             # too few axes: refused, named
    wait_for(lambda: 'needs axis 3' in teleop.output(), 10, what='the refusal in the log')
    assert teleop.alive()


def test_bad_teleop_settings_stop_the_node_with_one_line(ros_node):
    import subprocess
    done = subprocess.run([str(executable('sct_learner', 'teleop')), '--ros-args', '-p',
                           'input:=joy', '-p', 'joy_scale:=[1.0]'], capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2
    assert 'joy_scale has 1 entries for 3 joy_axes' in done.stderr


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory):
    """Two demonstration episodes of the scripted stand-in, recorded through the graph."""
    tmp = tmp_path_factory.mktemp('demos')
    proc, log = start_bringup(tmp, '--run', 'demos', '--record-demos', '2', '--teleop',
                              'scripted', '--seed', '3')
    code, console = finish(proc, log, 300)
    assert code == 0, console
    bags = sorted((tmp / 'bags').glob('demos*'))
    assert bags, console
    records = [json.loads(line) for line in
               (tmp / 'runs' / 'demos' / 'episodes.jsonl').read_text().splitlines()]
    return bags[0], records


def test_recorded_demos_load_with_their_steps_and_the_runs_rewards(demo_bag):
    from sct_learner.bags.demos import demos_from_bag
    from sct_learner.bags.episodes import episode_table_from_bag
    from sct_learner.bags.reader import iter_decoded
    from sct_learner.demos import all_transitions, replay_engine
    bag, records = demo_bag
    assert len(records) == 2
    assert all(r['intervention_steps'] == r['length'] for r in records)  # all the person's
    table = episode_table_from_bag(bag)
    assert [r.intervention_steps for r in table] == [r['length'] for r in records]
    demos, skipped = demos_from_bag(bag)
    assert skipped == []
    assert [d.length for d in demos] == [r['length'] for r in records]
    assert [d.outcome for d in demos] == [r['outcome'] for r in records]
    shaped = all_transitions(demos, replay_engine('sct-shaped'))
    assert len(shaped) == sum(r['length'] for r in records)
    # The graph ran sct-shaped: recomputed, the rewards are the engine's own.
    online = [float(m.reward) for _, _, m in iter_decoded(bag, ['/sct/status'])]
    assert [t[2] for t in shaped] == pytest.approx(online, abs=1e-4)
    # the actions are the commands the engine received
    sent = [list(m.action) for _, _, m in iter_decoded(bag, ['/sct/action'])]
    assert np.allclose([t[1] for t in shaped], np.clip(sent, -1, 1), atol=1e-6)
    sparse = all_transitions(demos, replay_engine('sct-sparse'))
    from sct_core.rewards import action_cost, make_reward
    weights = make_reward('sct-sparse').params.action_weights or None
    expected = [-action_cost(t[1].astype(float).tolist(), weights) +
                (20.0 if t[4] and d_out == 'success' else -20.0 if t[4] else 0.0)
                for t, d_out in zip(sparse, [d.outcome for d in demos for _ in range(d.length)])]
    assert [t[2] for t in sparse] == pytest.approx(expected, abs=1e-5)


def test_train_fills_its_buffer_from_the_bag_and_a_person_intervenes_mid_episode(
        demo_bag, tmp_path, ros_node):
    from stable_baselines3.common.save_util import load_from_pkl
    bag, records = demo_bag
    demo_steps = sum(r['length'] for r in records)
    # The stand-in presses the takeover button before step 10 and again before step 30.
    ros_node('sct_learner', 'scripted_person', '--ros-args', '-p', 'takeover_steps:=[10, 30]')
    proc, log = start_bringup(tmp_path, '--run', 'helped', '--condition', 'sct-sparse',
                              '--teleop', 'joy', '--episodes', '1', '--record', 'false',
                              train=['--demos', str(bag)],
                              params=['sac.bc_steps:=50', 'sac.critic_warmup_steps:=50'])
    code, console = finish(proc, log, 300)
    assert code == 0, console
    run = tmp_path / 'runs' / 'helped'
    info = json.loads((run / 'demos.json').read_text())
    assert info['transitions'] == demo_steps and info['episodes'] == 2
    record = json.loads((run / 'episodes.jsonl').read_text().splitlines()[0])
    buf = load_from_pkl(run / 'checkpoints' / 'replay_buffer.pkl')
    n = info['transitions']
    assert buf.person[:n].all()
    # the sparse run's buffer holds the sparse rewards of the shaped recording
    from sct_learner.bags.demos import demos_from_bag
    from sct_learner.demos import all_transitions, replay_engine
    sparse = all_transitions(demos_from_bag(bag)[0], replay_engine('sct-sparse'))
    assert buf.rewards[:n, 0] == pytest.approx([t[2] for t in sparse], abs=1e-5)
    person = buf.person[n:buf.pos]
    steps = np.flatnonzero(person)
    assert 0 < record['intervention_steps'] < record['length']
    assert len(steps) == record['intervention_steps']
    # one stretch, from around the press before step 10 to around the one before step 30
    assert steps.tolist() == list(range(steps[0], steps[0] + len(steps)))
    assert 10 <= steps[0] <= 13 and 28 <= steps[-1] <= 33, steps.tolist()
