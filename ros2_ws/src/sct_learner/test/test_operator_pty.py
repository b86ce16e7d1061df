"""The operator node driven through a pseudo-terminal, judging for the learner's GraphBackend.

The test process holds the learner side (sct_learner.graph_backend.GraphBackend with
feedback='operator') and a stand-in for sct_engine that ends every episode after one step; the
operator runs as its own process on a pty, and keys are typed into it as a person would.
"""
import subprocess
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rlsct_testing import Spinner, Terminal, executable, wait_for
from sct_msgs.msg import EpisodeOutcome, SctAction, SctStatus
from sct_msgs.srv import ResetEpisode

from sct_learner.graph_backend import GraphBackend

pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)


class EngineStandIn:
    """Answers /sct/reset_episode and ends every episode with the status of its first step."""

    def __init__(self):
        self.node = rclpy.create_node('engine_stand_in')
        self.status_pub = self.node.create_publisher(SctStatus, '/sct/status', QOS)
        self.node.create_subscription(SctAction, '/sct/action', self._on_action, QOS)
        self.node.create_service(ResetEpisode, '/sct/reset_episode', self._on_reset)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def _on_reset(self, request, response):
        response.success = True
        response.initial_status.episode = request.episode
        response.initial_status.state = 'Translational'
        response.initial_status.observation = [0.0] * 6
        return response

    def _on_action(self, msg):
        status = SctStatus(episode=msg.episode, step=msg.step, state='Pour',
                           previous_state='Tilt', transition_distance=0.2, reward=1.5,
                           observation=[0.1] * 6, truncated=True,
                           outcome=EpisodeOutcome.OUTCOME_TIMEOUT)
        self.status_pub.publish(status)

    def close(self):
        self.spinner.stop()
        self.node.destroy_node()


@pytest.fixture
def desk():
    rclpy.init()
    engine = EngineStandIn()
    learner = rclpy.create_node('learner_side')
    terminal = Terminal([str(executable('sct_learner', 'operator')), '--ros-args',
                         '-p', 'grace_period:=0.8', '-p', 'remind_every:=1.0'])
    yield terminal, learner
    code = terminal.stop()
    print(f'--- operator screen (exit {code}) ---\n{terminal.text()[-3000:]}')
    engine.close()
    learner.destroy_node()
    rclpy.shutdown()


def test_judgment_typed_on_the_terminal_reaches_the_learner(desk):
    terminal, learner = desk
    terminal.wait_for('no episode yet')
    mark = terminal.mark()
    terminal.type('s')  # nothing has ended: refused, nothing published
    terminal.wait_for('refused: no episode is waiting', since=mark)

    backend = GraphBackend(learner, 3, step_timeout=10.0, reset_timeout=10.0,
                           feedback='operator', remind_every=1.0)
    wait_for(lambda: learner.count_publishers('/sct/episode_outcome') > 0, 10,
             what='the operator publisher')
    backend.reset(4, None)
    result = {}
    stepper = threading.Thread(
        target=lambda: result.update(t=backend.step(4, 0, np.zeros(3))), daemon=True)
    stepper.start()
    terminal.wait_for('EPISODE 4 ENDED after 1 steps')

    # A judgment of another episode is refused by the learner, which keeps waiting.
    wrong = learner.create_publisher(EpisodeOutcome, '/sct/episode_outcome', QOS)
    wrong.publish(EpisodeOutcome(episode=3, outcome=EpisodeOutcome.OUTCOME_SUCCESS,
                                 source='operator'))
    wait_for(lambda: backend.refused_outcomes == 1, 5, what='the wrong episode refused')
    assert stepper.is_alive()

    mark = terminal.mark()
    terminal.type('p')
    terminal.wait_for('episode 4: spill', since=mark)
    terminal.type('u')
    terminal.wait_for('undone: episode 4 waits for a judgment again', since=mark)
    time.sleep(1.2)  # past the grace period: the undone spill was never published
    assert stepper.is_alive()
    terminal.type('s')
    stepper.join(10)
    assert not stepper.is_alive(), 'the learner did not get the judgment'
    assert result['t'].outcome == 'success'
    # The judgment ends the episode as a terminal event with the condition's success reward
    # in place of the engine's terminal term (0 at the step limit): 1.5 + 20.
    assert result['t'].terminated and not result['t'].truncated
    assert result['t'].reward == 21.5 and result['t'].reward_terms['terminal'] == 20.0
    terminal.wait_for('published: episode 4 = success', since=mark)
    terminal.wait_for('outcomes on the topic: 3=success (operator), 4=success (operator)',
                      since=mark)

    mark = terminal.mark()
    terminal.type('u')
    terminal.wait_for('too late to undo', since=mark)
    terminal.type('r')  # no bridge in this test: the operator says so
    terminal.wait_for('is not served', since=mark)
    terminal.type('q')
    terminal.proc.wait(10)
    assert terminal.proc.returncode == 0


def test_help_exits_without_a_graph():
    out = subprocess.run([str(executable('sct_learner', 'operator')), '--help'],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and 'grace_period' in out.stdout
