"""The learner's waits over real DDS: a reset whose answer does not arrive, and what the
learner says when an answer stays out.

The test process holds the learner side (sct_learner.graph_backend.GraphBackend) and a stand-in
for sct_engine's /sct/reset_episode that keeps its first request unanswered, as a lost answer
leaves it (the engine's own answer to a resent request is tested in sct_core's
test_engine_node.py).
"""
import threading
import time

import pytest
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rlsct_testing import Spinner
from sct_msgs.srv import ResetEpisode

from sct_learner.graph_backend import GraphBackend, GraphError

pytestmark = pytest.mark.ros


class HoldingEngine:
    """Serves /sct/reset_episode; the first ``hold`` requests are kept until close()."""

    def __init__(self, hold: int):
        self.hold = hold
        self.requests = []
        self.released = threading.Event()
        self.node = rclpy.create_node('engine_stand_in')
        self.node.create_service(ResetEpisode, '/sct/reset_episode', self._on_reset,
                                 callback_group=ReentrantCallbackGroup())
        self.executor = MultiThreadedExecutor(num_threads=4)
        self.executor.add_node(self.node)
        self.spinner = Spinner(self.executor)

    def _on_reset(self, request, response):
        self.requests.append((request.episode, request.seed, request.request_id))
        if len(self.requests) <= self.hold:
            self.released.wait(30.0)
        response.success = True
        response.message = f'answer to request {len(self.requests)}'
        response.initial_status.episode = request.episode
        response.initial_status.state = 'Translational'
        response.initial_status.observation = [0.0] * 6
        return response

    def close(self):
        self.released.set()
        self.spinner.stop()
        self.node.destroy_node()


@pytest.fixture
def learner():
    rclpy.init()
    node = rclpy.create_node('learner_side')
    engines = []

    def start(hold, **options):
        engines.append(HoldingEngine(hold))
        return engines[-1], GraphBackend(node, 3, recorder='', **options)

    yield start
    for engine in engines:
        engine.close()
    node.destroy_node()
    rclpy.shutdown()


def test_an_unanswered_reset_is_sent_again_with_the_same_request_id(learner):
    engine, backend = learner(hold=1, reset_timeout=20.0, reset_retry=0.5)
    began = time.monotonic()
    t = backend.reset(7, 12)
    assert time.monotonic() - began < 5.0
    assert t.state == 'Translational'
    assert len(engine.requests) == 2, engine.requests
    (first, second) = engine.requests
    assert first == second and first[:2] == (7, 12) and first[2] != 0
    # The next episode's reset is a request of its own.
    backend.reset(8, 13)
    assert engine.requests[2][:2] == (8, 13) and engine.requests[2][2] != first[2]


def test_resends_back_off_and_a_reset_nothing_answers_fails_with_the_reason(learner):
    engine, backend = learner(hold=100, reset_timeout=3.2, reset_retry=0.4)
    with pytest.raises(GraphError, match='/sct/reset_episode did not answer episode 2 within 3 s'):
        backend.reset(2, None)
    # Sent at 0 s and again at 0.4, 0.8 and 1.6 s: the interval doubles (every 0.4 s: 8).
    assert 3 <= len(engine.requests) <= 4, engine.requests
    assert len({r for r in engine.requests}) == 1 and engine.requests[0][1] == -1


def test_without_the_retry_the_request_goes_once(learner):
    engine, backend = learner(hold=100, reset_timeout=1.5, reset_retry=0.0)
    with pytest.raises(GraphError, match='did not answer episode 3 within 2 s'):
        backend.reset(3, 1)
    assert len(engine.requests) == 1


def test_a_negative_retry_interval_is_refused(learner):
    with pytest.raises(ValueError, match=r'reset_retry must be >= 0 \(0: never\), not -1.0'):
        learner(hold=0, reset_retry=-1.0)


def test_a_robot_state_that_came_just_after_the_request_does_not_hide_a_silent_robot(learner):
    """The robot's state of the step before may reach the learner after the engine's status
    of it, just after the next action went out: the robot has still gone silent since."""
    _, backend = learner(hold=0)
    now = time.monotonic()
    backend.last_seen['/robot/state'] = now - 2.98
    backend.last_seen['/sct/status'] = now - 0.2    # the engine still talks (a late status)
    text = backend.diagnose(since=now - 3.0)
    assert '/robot/state went silent (last message 3.0 s ago): the sim or sara_bridge' in text
    assert '/sct/status went silent' not in text
    backend.last_seen['/sct/status'] = now - 3.5
    assert '/sct/status went silent (last message 3.5 s ago): sct_engine' in (
        backend.diagnose(since=now - 3.0))


def test_a_status_that_spilled_with_its_collision_gives_the_spill_to_the_episode_summary():
    """SctGymEnv counts an episode as spilled where its transition's info has robot_spill
    (the in-process backend sets it from the sim's events; here the engine's status)."""
    from sct_msgs.msg import EpisodeOutcome, SctStatus

    from sct_learner.graph_backend import transition_from_status
    both = transition_from_status(SctStatus(
        terminated=True, outcome=EpisodeOutcome.OUTCOME_COLLISION, robot_spill=True))
    assert both.outcome == 'collision' and both.info == {'robot_spill': True}
    alone = transition_from_status(SctStatus(
        terminated=True, outcome=EpisodeOutcome.OUTCOME_COLLISION))
    assert alone.info == {'robot_spill': False}
