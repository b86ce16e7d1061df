"""Backend of SctGymEnv over the ROS graph: one SctAction out, the matching SctStatus back.

Waiting is always bounded.  When the graph stays silent, the error names what is missing: the
engine (no subscriber on /sct/action, no /sct/reset_episode), the robot (no publisher of
/robot/state, no /robot/reset), or the judge (no publisher of /sct/episode_outcome).
"""
from __future__ import annotations

import secrets
import time
from typing import Optional

import numpy as np
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sct_msgs.msg import EpisodeOutcome, RobotState, SctAction, SctStatus
from sct_msgs.srv import ResetEpisode
from sct_core.rewards import Outcome
from std_msgs.msg import UInt32

from sct_learner.bags.typestore import EPISODE_SAVED_TOPIC
from sct_sim.env import Transition

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
def outcome_name(code: int) -> str:
    """'success', 'spill', ... for an EpisodeOutcome.OUTCOME_* value ('aborted' if unknown)."""
    return Outcome(code).name.lower() if code in _CODES else 'aborted'


_CODES = frozenset(int(o) for o in Outcome)


def end_reason(t: Transition) -> str:
    """Why the engine ended an episode, in words, from its last transition."""
    if t.truncated:
        return 'step limit reached' if t.outcome == 'timeout' else f'truncated: {t.outcome}'
    return f'the robot reported {t.outcome}'


class GraphError(RuntimeError):
    """The graph did not answer in time; the message says which part is missing."""


def transition_from_status(msg: SctStatus) -> Transition:
    return Transition(observation=np.asarray(msg.observation, dtype=np.float32),
                      reward=float(msg.reward), terminated=bool(msg.terminated),
                      truncated=bool(msg.truncated),
                      outcome=outcome_name(msg.outcome), state=msg.state,
                      transition_distance=float(msg.transition_distance),
                      reward_terms=dict(zip(msg.reward_term_names, msg.reward_terms)),
                      constraints_acted=tuple(msg.constraints_acted),
                      info={'robot_spill': bool(msg.robot_spill)})


class GraphBackend:
    """Talks to sct_engine through ``node`` (a node of the caller, spun here while waiting)."""

    def __init__(self, node: Node, n_inputs: int, step_timeout: float = 10.0,
                 reset_timeout: float = 60.0, feedback: str = 'sim',
                 outcome_timeout: float = 0.0, remind_every: float = 15.0,
                 condition: str = 'sct-shaped', recorder: str = 'sct_recorder',
                 reset_retry: float = 2.0):
        from sct_core.rewards import make_reward
        self.recorder = recorder
        """Node name of the bag recorder waited for when it runs (empty: never wait)."""
        self._recorder_ok = None  # None: not looked for yet
        self.node = node
        self.terminal = make_reward(condition).params
        self.n_inputs = n_inputs
        self.step_timeout = step_timeout
        self.reset_timeout = reset_timeout
        if not reset_retry >= 0.0:
            raise ValueError(f'reset_retry must be >= 0 (0: never), not {reset_retry}')
        self.reset_retry = reset_retry
        """Seconds without an answer before the reset request is sent again (0: never)."""
        self.feedback = feedback
        self.outcome_timeout = outcome_timeout
        self.remind_every = remind_every
        self.pub = node.create_publisher(SctAction, '/sct/action', QOS)
        self.reset_client = node.create_client(ResetEpisode, '/sct/reset_episode')
        self._statuses: dict[tuple[int, int], SctStatus] = {}
        self._outcomes: dict[int, EpisodeOutcome] = {}
        self.dropped = 0
        self.refused_outcomes = 0
        self.episode: Optional[int] = None
        self._answered_at = 0.0
        # An executor of the node's own context, so the backend works in any context.
        self.executor = EventsExecutor(context=node.context)
        self.executor.add_node(node)
        node.create_subscription(SctStatus, '/sct/status', self._on_status, QOS)
        node.create_subscription(EpisodeOutcome, '/sct/episode_outcome', self._on_outcome, QOS)
        # Liveness of each side, for the diagnosis: DDS keeps a killed peer on the graph for
        # its whole lease, so "has a publisher" alone does not tell that it still answers.
        # Robot states are taken raw (never deserialized): only their arrival time matters.
        self.last_seen = {'/robot/state': None, '/sct/status': None}
        node.create_subscription(RobotState, '/robot/state', self._on_robot_state, QOS, raw=True)
        # Episodes whose end the recorder has in its file (record_node: /bag/episode_saved).
        self._saved: set[int] = set()
        self._saved_sub = node.create_subscription(UInt32, EPISODE_SAVED_TOPIC,
                                                   lambda msg: self._saved.add(msg.data), QOS)

    # -- message intake ------------------------------------------------------------------
    def _on_robot_state(self, _raw: bytes):
        self.last_seen['/robot/state'] = time.monotonic()

    def _on_status(self, msg: SctStatus):
        self.last_seen['/sct/status'] = time.monotonic()
        if msg.episode != self.episode:
            self.dropped += 1
            return
        self._statuses[(msg.episode, msg.step)] = msg

    def _on_outcome(self, msg: EpisodeOutcome):
        # With the sim's automatic judge the status of the last step carries the outcome, and
        # the judge's message may arrive after the next episode started: nothing to wait for.
        if self.feedback != 'operator' or msg.source != 'operator':
            return
        if msg.episode != self.episode:
            self.refused_outcomes += 1
            self.node.get_logger().warning(
                f'refused a judgment for episode {msg.episode} from {msg.source!r}: '
                f'the running episode is {self.episode}')
            return
        self._outcomes[msg.episode] = msg

    def _spin_until(self, done, timeout: Optional[float]):
        deadline = None if timeout is None else time.monotonic() + timeout
        while not done():
            if deadline is not None and time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    # -- diagnosis -----------------------------------------------------------------------
    def diagnose(self, since: Optional[float] = None) -> str:
        """What is missing or silent; ``since``: when the unanswered request was sent.

        A side counts as silent when nothing of it arrived over the later half of the wait:
        the robot's state of the step before can reach the learner after the engine's status
        of that step (two publishers, two readers), just after the request went out.
        """
        n = self.node
        missing = []
        if since is not None:
            quiet_from = since + (time.monotonic() - since) / 2.0
            for topic, who in (('/robot/state', 'the sim or sara_bridge'),
                               ('/sct/status', 'sct_engine')):
                last = self.last_seen[topic]
                if last is None or last < quiet_from:
                    ago = 'never' if last is None else f'{time.monotonic() - last:.1f} s ago'
                    missing.append(f'{topic} went silent (last message {ago}): {who} stopped '
                                   f'answering')
        if n.count_subscribers('/sct/action') == 0:
            missing.append('nobody subscribes /sct/action (is sct_engine running?)')
        if n.count_publishers('/sct/status') == 0:
            missing.append('nobody publishes /sct/status (is sct_engine running?)')
        if n.count_publishers('/robot/state') == 0:
            missing.append('nobody publishes /robot/state (is the sim or sara_bridge running?)')
        if n.count_subscribers('/robot/target_pose') == 0:
            missing.append('nobody subscribes /robot/target_pose (is the sim or sara_bridge '
                           'running?)')
        names = sorted(n.get_node_names())
        found = ', '.join(names) if names else 'none'
        return ('; '.join(missing) or 'every topic has its peers, but no answer came') + \
            f'; nodes seen: {found}'

    #: Seconds the learner looks for a running bag recorder before episode 1.
    RECORDER_DISCOVERY = 5.0

    # -- Backend API ---------------------------------------------------------------------
    def wait_for_graph(self, timeout: float):
        """Block until /sct/reset_episode is served and, when a bag recorder runs, until it
        records every graph topic and has matched this learner's actions; or raise GraphError.

        Without the second wait the first actions of a run can miss the bag: the learner's
        /sct/action publisher is new, and the recorder can match it after episode 1 began.
        """
        if not self.reset_client.wait_for_service(timeout_sec=timeout):
            raise GraphError(f'/sct/reset_episode is not served after {timeout:.0f} s: is '
                             f'sct_engine running? {self.diagnose()}')
        if not self.recorder or self._recorder_ok is not None:
            return
        # Once, before the first episode: a recorder started with the graph is discovered
        # about when the engine is, but on a loaded machine a second or more later (1 s was
        # too short in CI): give it RECORDER_DISCOVERY seconds.  Without a recorder that is
        # the delay of the run's start.
        self._recorder_ok = False
        if not self._spin_until(lambda: self.recorder in self.node.get_node_names(),
                                self.RECORDER_DISCOVERY):
            return
        if not self._spin_until(self._recorder_ready, timeout):
            raise GraphError(f'the bag recorder {self.recorder!r} runs but did not record '
                             f'{", ".join(self._recorder_missing())} within {timeout:.0f} s')
        self._recorder_ok = True

    def _recorder_missing(self) -> list:
        from sct_learner.bags.typestore import GRAPH_TOPICS
        n = self.node
        missing = [t for t in GRAPH_TOPICS if not any(
            i.node_name == self.recorder for i in n.get_subscriptions_info_by_topic(t))]
        # Matched, not only seen: every subscriber of /sct/action, the recorder among them.
        if self.pub.get_subscription_count() < len(
                n.get_subscriptions_info_by_topic('/sct/action')):
            missing.append('this learner\'s /sct/action')
        # The recorder's confirmations of saved episodes reach this learner.
        if self._saved_sub.get_publisher_count() < 1:
            missing.append(EPISODE_SAVED_TOPIC)
        return missing

    def _recorder_ready(self) -> bool:
        return not self._recorder_missing()

    # -- the person (sct_learner.teleop_node) -------------------------------------------
    def enable_teleop(self, always: bool):
        """Take the person's commands from `teleop`: at every step (``always``, a demonstration
        recording) or while the person has taken over (/sct/teleop/engaged, interventions).
        The backend is then the SctGymEnv's ``person``."""
        from rclpy.qos import DurabilityPolicy
        from std_msgs.msg import Bool
        from sct_learner.teleop_node import ACTION_TOPIC, ENGAGED_TOPIC
        self.teleop_always = always
        self.engaged = False
        self._teleop = None           # (receive time, command) of the latest teleop message
        self._answered_at = 0.0       # when the latest status or reset answer arrived
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(SctAction, ACTION_TOPIC, self._on_teleop, QOS)
        self.node.create_subscription(Bool, ENGAGED_TOPIC, self._on_engaged, latched)

    def _on_teleop(self, msg: SctAction):
        if msg.source != SctAction.SOURCE_PERSON or len(msg.action) != self.n_inputs:
            self.node.get_logger().warning(
                f'refused a teleop command with source {msg.source} and {len(msg.action)} '
                f'values (expected the person\'s, {self.n_inputs} values)',
                throttle_duration_sec=5.0)
            return
        self._teleop = (time.monotonic(), np.asarray(msg.action, dtype=np.float64))

    def _on_engaged(self, msg):
        if bool(msg.data) != self.engaged:
            self.engaged = bool(msg.data)
            self.node.get_logger().info('the person takes over' if self.engaged
                                        else 'the person hands back to the policy')

    def command(self, episode: int, step: int, observation, state: str):
        """The person's command for this step, or None while the policy drives.

        The command must have been sent after the previous step's status arrived (the person
        saw where the robot is): waiting for it paces the steps at teleop's rate.  When none
        comes within step_timeout the recording stops with an error naming teleop; during
        training the policy takes over again, with a warning.
        """
        self.executor.spin_once(timeout_sec=0.0)
        if not (self.teleop_always or self.engaged):
            return None
        since = self._answered_at
        if self._spin_until(lambda: self._teleop is not None and self._teleop[0] > since,
                            self.step_timeout):
            return self._teleop[1]
        why = (f'no command from teleop on /sct/teleop/action for episode {episode} step '
               f'{step} within {self.step_timeout:.1f} s (is `ros2 run sct_learner teleop` '
               f'running? publishers: {self.node.count_publishers("/sct/teleop/action")})')
        if self.teleop_always:
            raise GraphError(why)
        self.node.get_logger().warning(why + '; the policy drives again')
        self.engaged = False
        return None

    def _call_reset(self, request):
        """The engine's answer to ``request``.  A service answer is lost when the server's side
        of discovery has not yet matched the caller's response reader (Fast DDS waits 100 ms
        for the match, rmw_fastrtps#467): while nothing has answered, the same request (same
        ``request_id``, which the engine answers again without a second reset) goes again
        after ``reset_retry`` seconds, then after twice as long each time."""
        futures = [self.reset_client.call_async(request)]
        start = time.monotonic()
        resend_at = self.reset_retry if self.reset_retry > 0.0 else self.reset_timeout
        try:
            while not self._spin_until(lambda: any(f.done() for f in futures),
                                       min(resend_at, self.reset_timeout)
                                       - (time.monotonic() - start)):
                waited = time.monotonic() - start
                if waited >= self.reset_timeout:
                    raise GraphError(f'/sct/reset_episode did not answer episode '
                                     f'{request.episode} within {self.reset_timeout:.0f} s: '
                                     f'{self.diagnose()}')
                self.node.get_logger().warning(
                    f'episode {request.episode}: /sct/reset_episode has not answered in '
                    f'{waited:.1f} s; sending the request again')
                futures.append(self.reset_client.call_async(request))
                resend_at *= 2.0
            return next(f for f in futures if f.done()).result()
        finally:
            for f in futures:
                if not f.done():
                    self.reset_client.remove_pending_request(f)

    def reset(self, episode: int, seed: Optional[int]) -> Transition:
        self.wait_for_graph(self.reset_timeout)
        self.episode = episode
        self._statuses.clear()
        self._outcomes.pop(episode, None)
        request = ResetEpisode.Request(episode=episode, seed=-1 if seed is None else int(seed),
                                       request_id=secrets.randbits(63) + 1)
        response = self._call_reset(request)
        if not response.success:
            raise GraphError(f'reset of episode {episode} failed: {response.message}')
        self._answered_at = time.monotonic()
        return transition_from_status(response.initial_status)

    def step(self, episode: int, step: int, action: np.ndarray,
             person: bool = False) -> Transition:
        msg = SctAction(episode=episode, step=step,
                        action=[float(a) for a in np.asarray(action).ravel()],
                        source=SctAction.SOURCE_PERSON if person else SctAction.SOURCE_POLICY)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
        key = (episode, step)
        sent = time.monotonic()
        if not self._spin_until(lambda: key in self._statuses, self.step_timeout):
            raise GraphError(f'no /sct/status for episode {episode} step {step} within '
                             f'{self.step_timeout:.1f} s: {self.diagnose(since=sent)}')
        t = transition_from_status(self._statuses.pop(key))
        if (t.terminated or t.truncated) and self._recorder_ok:
            self._wait_saved(episode, sent)
        self._answered_at = time.monotonic()
        if t.outcome == 'aborted':
            # The engine gave up on the step: the robot did not answer its target in time.
            raise GraphError(f'sct_engine aborted episode {episode} at step {step}: '
                             f'{self.diagnose(since=sent)}')
        if (t.terminated or t.truncated) and self.feedback == 'operator':
            t = self._with_operator_judgment(episode, step + 1, t)
        return t

    def _wait_saved(self, episode: int, sent: float):
        """Until the recorder says the episode's end is in the bag: what the learner then
        stores, checkpoints and logs is in the bag too, whenever the recorder dies."""
        if not self._spin_until(lambda: episode in self._saved, self.step_timeout):
            raise GraphError(f'the bag recorder {self.recorder!r} did not confirm within '
                             f'{self.step_timeout:.1f} s that the end of episode {episode} is '
                             f'in the bag ({EPISODE_SAVED_TOPIC}); the episode is not logged: '
                             f'{self.diagnose(since=sent)}')
        self._saved.discard(episode)

    def _with_operator_judgment(self, episode: int, steps: int, t: Transition) -> Transition:
        """Wait for the person's judgment of this exact episode; never guess it."""
        log = self.node.get_logger()
        start = time.monotonic()
        log.info(f'episode {episode} ended after {steps} steps ({end_reason(t)}); waiting for '
                 f'the operator\'s judgment')
        while episode not in self._outcomes:
            if self.outcome_timeout and time.monotonic() - start > self.outcome_timeout:
                raise GraphError(f'no operator judgment for episode {episode} within '
                                 f'{self.outcome_timeout:.0f} s')
            if not self._spin_until(lambda: episode in self._outcomes, self.remind_every):
                n = self.node.count_publishers('/sct/episode_outcome')
                hint = '' if n else ' (no operator node publishes /sct/episode_outcome)'
                log.warning(f'still waiting for the judgment of episode {episode}{hint}')
        return self.apply_judgment(t, self._outcomes[episode].outcome)

    def apply_judgment(self, t: Transition, outcome_code: int) -> Transition:
        """The last transition of an episode as the person judged it.

        The engine ended the episode at its step limit without knowing the result; the
        judgment replaces the terminal reward term with the condition's terminal reward for the
        judged outcome, and a judged success, spill or failure is a terminal event (SAC does
        not bootstrap through it).
        """
        from sct_core.rewards import TERMINAL
        outcome = Outcome(outcome_code) if outcome_code in _CODES else Outcome.FAILURE
        old = t.reward_terms.get('terminal', 0.0)
        new = float(self.terminal.value(outcome))
        t.reward = t.reward - old + new
        t.reward_terms = dict(t.reward_terms, terminal=new)
        t.outcome = outcome_name(int(outcome))
        if outcome in TERMINAL:
            t.terminated, t.truncated = True, False
        return t

    def close(self):
        self.executor.remove_node(self.node)
        self.executor.shutdown()
