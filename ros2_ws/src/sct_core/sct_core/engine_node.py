"""sct_engine node: runs the SCT engine between the learner and the robot.

    /sct/action (SctAction) -> [engine.command] -> /robot/target_pose (PoseStamped)
    /robot/state (RobotState answering that target) -> [engine.update] -> /sct/status (SctStatus)
    /sct/reset_episode (ResetEpisode) -> forwarded to /robot/reset (ResetRobot)

The node only converts messages, holds parameters and episode bookkeeping; all SCT logic is in
sct_core.engine.  Policies (see the package README):

* Actions: NaN / inf / wrong length -> rejected, replaced by the zero action (the robot holds
  its pose, projected on the state's constraints) and answered with a normal status;
  finite values outside [-1, 1] -> clipped.  Counted in actions_rejected / actions_clamped.
* Messages of another episode, of a step other than the expected one (stale, duplicate,
  ahead), arriving while a step is in progress or after the episode ended, and robot states
  older than the last one accepted, are dropped (no answer) and counted in messages_dropped.
  A robot state equal to the last one accepted (same stamp and step: a robot repeating its
  last measurement, as the sim does while it holds after an episode's end) carries nothing
  new and is ignored without counting.
* A step is answered by a robot state carrying the target's stamp.  With step_period = 0 the
  first such state ends the step (lock-step robot).  With step_period > 0 (a robot streaming
  states: the sim in real time, the hardware bridge) the step ends at the first such state
  measured step_period after the state the step was planned from, on the robot's clock (the
  states' stamps), less half the robot's state interval, so the nearest sample counts; a state
  reporting an event that ends the episode ends the step at once.  If no state ends the step
  within response_timeout (steady time), the step is answered with terminated = true and
  outcome ABORTED, so a learner never waits forever.
"""
import array
import math
import sys
import threading
import time

import rclpy
import rclpy.utilities
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sct_msgs.msg import EpisodeOutcome, RobotState, SctAction, SctStatus
from sct_msgs.srv import ResetEpisode, ResetRobot

from .engine import CLAMPED, REJECTED, SctEngine, sanitize_action
from .geometry import Scene
from .loader import load_template
from .node_spin import spin_with_reset_thread
from .param_spec import Param, ParamError, argument_parser
from .rewards import Events, Outcome, make_reward
from .ros_conversions import pose_to_se3, se3_to_pose
from .ros_params import declare_strict

assert int(Outcome.ABORTED) == EpisodeOutcome.OUTCOME_ABORTED

PARAMETERS = tuple(Param(*p) for p in (
    ('template', 'pouring', 'template name (config/<name>.yaml of sct_core) or a YAML path'),
    ('condition', 'sct-shaped', 'reward condition: sct-shaped, sct-sparse, shaped or sparse'),
    ('action_scale', 1.0, 'factor on the validated action before the Input Mapping (> 0)'),
    ('step_period', 0.0, 'robot time (s, state stamps) from the state a step is planned from '
                         'to the state that ends it; 0: the first state answering the target '
                         '(lock-step)'),
    ('response_timeout', 5.0, 'steady seconds to wait for the robot to answer a target'),
    ('reset_timeout', 10.0, 'seconds to wait for /robot/reset'),
    ('reset_retry', 2.0, 'seconds without any answer from /robot/reset before the request '
                         'is sent again (a response can be lost while the robot has not yet '
                         'discovered the engine; 0: never)'),
    ('max_steps', 0, 'truncate episodes after this many steps (0: robot timeout flag only)'),
    ('base_frame', 'base', 'frame_id of targets when the robot state gives none'),
    ('template_overrides', '', 'YAML mapping overriding template parameters'),
    ('reward_overrides', '', 'YAML mapping overriding reward parameters'),
))


def stamp_ns(t):
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def ns_to_time(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def scene_from_state(msg):
    if len(msg.object_names) != len(msg.object_poses):
        raise ValueError(f'{len(msg.object_names)} object names for '
                         f'{len(msg.object_poses)} object poses')
    return Scene({n: pose_to_se3(p) for n, p in zip(msg.object_names, msg.object_poses)})


def events_from_state(msg):
    return Events(success=msg.success, collision=msg.collision, spill=msg.spill,
                  timeout=msg.timeout)


def ends_episode(msg):
    """The robot state reports an event that ends the episode."""
    return msg.success or msg.collision or msg.spill or msg.timeout


class _Pending:
    __slots__ = ('step', 'stamp_ns', 'planned_ns', 'answered_ns', 'constraints_acted')

    def __init__(self, step, stamp, planned_ns, constraints_acted):
        self.step = step
        self.constraints_acted = constraints_acted  # of the plan that made the target
        self.stamp_ns = stamp
        self.planned_ns = planned_ns  # robot stamp of the state the step was planned from
        self.answered_ns = None  # robot stamp of the latest state answering the target


class SctEngineNode(Node):

    def __init__(self, argv=None, **node_options):
        # node_options (rclpy Node keywords: context, cli_args, ...) let another process host
        # the node on its own executor (sct_learner.hosted).
        super().__init__('sct_engine', **node_options)
        values = self.values = declare_strict(self, PARAMETERS, argv)
        overrides = self._yaml_param('template_overrides')
        self.template = load_template(values['template'], overrides)
        reward = make_reward(values['condition'], self._yaml_param('reward_overrides'),
                             self.template.target_frame)
        self.engine = SctEngine(self.template, reward, values['action_scale'],
                                values['max_steps'])
        self.step_period = values['step_period']
        self.response_timeout = values['response_timeout']
        self.reset_timeout = values['reset_timeout']
        self.reset_retry = values['reset_retry']
        self.base_frame = values['base_frame']
        if self.step_period < 0.0 or not self.response_timeout > 0.0:
            raise ValueError('step_period must be >= 0 and response_timeout > 0')
        if not self.reset_retry >= 0.0:
            raise ValueError(f'reset_retry must be >= 0 (0: never), not {self.reset_retry}')

        self._lock = threading.RLock()
        self._episode = None
        self._ended = True
        self._expected_step = 0
        self._pending = None
        self._pose = None
        self._scene = None
        self._frame_id = self.base_frame
        self._last_state_key = None
        self._reset_state_key = None
        self._answered_reset = None  # (request_id, response) of the latest reset with an id
        self._state_interval_ns = 0  # robot time between the last two accepted states
        self._step_period_ns = int(round(self.step_period * 1e9))
        self._last_target_ns = 0
        self.actions_clamped = 0
        self.actions_rejected = 0
        self.messages_dropped = 0

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._target_pub = self.create_publisher(PoseStamped, '/robot/target_pose', qos)
        self._status_pub = self.create_publisher(SctStatus, '/sct/status', qos)
        # Every action must be applied or counted as dropped: a bounded queue would lose the
        # excess of a burst (stale, duplicate, foreign messages) before the node sees it.
        every = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(SctAction, '/sct/action', self._on_action, every)
        self.create_subscription(RobotState, '/robot/state', self._on_state, qos)
        # Watches a pending step: started with each target, it fires once response_timeout
        # after it unless the step is answered first (no callback on a step that is answered).
        self._timer = self.create_timer(self.response_timeout, self._on_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._timer.cancel()

        # The reset service blocks while it waits for /robot/reset, so it lives on a node of
        # its own, spun by its own thread (sct_core.node_spin): the stepping path keeps the
        # events executor, which costs far less per message than a multi-threaded one.
        # The forwarded /robot/reset call is answered on the main executor while the service
        # callback waits on the reset thread.
        self._reset_client = self.create_client(ResetRobot, '/robot/reset')
        self.reset_node = rclpy.create_node('sct_engine_reset', context=self.context)
        self.reset_node.create_service(ResetEpisode, '/sct/reset_episode', self._on_reset)
        self.get_logger().info(
            f'template {self.template.name!r} ({self.template.source}), condition '
            f'{reward.condition}, states {list(self.template.states)}, action scale '
            f'{self.engine.action_scale}, step period {self.step_period} s, max steps '
            f'{self.engine.max_steps or "from the robot"}')

    def _yaml_param(self, name):
        text = self.values[name]
        if not text:
            return None
        value = yaml.safe_load(text)
        if not isinstance(value, dict):
            raise ValueError(f'parameter {name} must be a YAML mapping, got {text!r}')
        return value

    # ---- helpers

    def _drop(self, why):
        self.messages_dropped += 1
        self.get_logger().warning(f'dropped: {why}', throttle_duration_sec=1.0)

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _status(self, episode, step):
        s = SctStatus()
        s.header.stamp = self.get_clock().now().to_msg()
        s.episode = episode
        s.step = step
        s.template_name = self.template.name
        s.actions_clamped = self.actions_clamped
        s.actions_rejected = self.actions_rejected
        s.messages_dropped = self.messages_dropped
        return s

    # ---- learner side

    def _on_action(self, msg):
        with self._lock:
            if self._episode is None or msg.episode != self._episode:
                return self._drop(f'action of episode {msg.episode} (current {self._episode})')
            if self._ended:
                return self._drop(f'action step {msg.step}: episode {msg.episode} has ended')
            if self._pending is not None:
                return self._drop(f'action step {msg.step} while step {self._pending.step} '
                                  'is in progress')
            if msg.step != self._expected_step:
                kind = 'stale or duplicate' if msg.step < self._expected_step else 'unexpected'
                return self._drop(f'{kind} action step {msg.step} (expected '
                                  f'{self._expected_step})')
            action, verdict, reason = sanitize_action(msg.action, self.template.n_inputs)
            if verdict == REJECTED:
                self.actions_rejected += 1
                self.get_logger().warning(f'step {msg.step}: action rejected ({reason}); '
                                          'holding the pose', throttle_duration_sec=1.0)
            elif verdict == CLAMPED:
                self.actions_clamped += 1
            plan = self.engine.plan(action, self._pose, self._scene)
            ns = max(self._now_ns(), self._last_target_ns + 1)
            self._last_target_ns = ns
            target = PoseStamped()
            target.header.stamp = ns_to_time(ns)
            target.header.frame_id = self._frame_id
            se3_to_pose(plan.target, target.pose)
            self._pending = _Pending(msg.step, ns, self._last_state_key[0],
                                     plan.constraints_acted)
            self._target_pub.publish(target)
            self._timer.reset()

    # ---- robot side

    def _on_state(self, msg):
        with self._lock:
            if self._episode is None:
                return
            if msg.episode != self._episode:
                return self._drop(f'robot state of episode {msg.episode} '
                                  f'(current {self._episode})')
            key = (stamp_ns(msg.header.stamp), msg.step)
            if key == self._reset_state_key or key == self._last_state_key:
                return  # the reset's initial state on the topic, or a repeated measurement
            if self._last_state_key is not None and key < self._last_state_key:
                return self._drop(f'robot state step {msg.step} older than the last one '
                                  'accepted')
            try:
                pose = pose_to_se3(msg.tool_pose)
                scene = scene_from_state(msg)
                self.engine.check_scene(scene)
            except ValueError as exc:
                return self._drop(f'invalid robot state step {msg.step}: {exc}')
            if self._last_state_key is not None:
                self._state_interval_ns = key[0] - self._last_state_key[0]
            self._last_state_key = key
            self._pose, self._scene = pose, scene
            if msg.header.frame_id:
                self._frame_id = msg.header.frame_id
            pending = self._pending
            if pending is not None and stamp_ns(msg.target_stamp) == pending.stamp_ns:
                pending.answered_ns = key[0]
                if self._ends_step(pending, msg):
                    self._finish((msg, pose, scene))

    def _ends_step(self, pending, msg):
        """Whether `msg`, a state answering the pending target, ends its step."""
        if not self._step_period_ns or ends_episode(msg):
            return True
        # The sample nearest to step_period after the planning state counts: at most half a
        # state interval early (and never more than half the period).
        slack = min(self._state_interval_ns, self._step_period_ns) // 2
        return pending.answered_ns - pending.planned_ns >= self._step_period_ns - slack

    def _on_timer(self):
        # Reset as the pending step's target went out and cancelled when the step ends:
        # firing means response_timeout has passed without an answer.
        with self._lock:
            self._timer.cancel()
            pending = self._pending
            if pending is None:
                return
            self._abort_step(pending)

    def _finish(self, answer):
        """The robot answered the pending step: update the engine, publish the status."""
        msg, pose, scene = answer
        pending = self._pending
        self._pending = None
        self._timer.cancel()
        result = self.engine.evaluate(pose, scene, events_from_state(msg))
        s = self._status(self._episode, pending.step)
        s.state = result.state
        s.previous_state = result.previous_state
        s.transition_distance = float(result.transition_distance)
        s.reward = float(result.reward)
        s.reward_term_names = list(result.reward_terms)
        # array.array: taken by the message as it is, no per-element checks.
        s.reward_terms = array.array('d', result.reward_terms.values())
        s.observation = array.array('d', result.observation)
        s.constraint_active = bool(pending.constraints_acted)
        s.constraints_acted = list(pending.constraints_acted)
        s.terminated = bool(result.terminated)
        s.truncated = bool(result.truncated)
        s.outcome = result.outcome_code
        s.robot_spill = bool(msg.spill)
        self._expected_step = pending.step + 1
        self._ended = result.terminated or result.truncated
        self._status_pub.publish(s)
        if self._ended:
            self.get_logger().info(f'episode {self._episode} ended after {pending.step + 1} '
                                   f'steps: {result.outcome} ({self._end_reason(msg)})')

    def _end_reason(self, msg):
        """Why the episode ended, in words: the robot's event or the engine's step limit."""
        if ends_episode(msg):
            return f'robot: {msg.event_detail or "event flag set"}'
        return f'step limit {self.engine.max_steps} of sct_engine'

    def _abort_step(self, pending):
        if pending.answered_ns is None:
            why = 'no robot state answered the target'
        else:
            # The robot answered, but its clock did not reach the step period: a lock-step
            # robot (one state per target) needs step_period 0.
            why = (f'the robot answered, but its states advanced only '
                   f'{(pending.answered_ns - pending.planned_ns) / 1e9:.3f} s of the step '
                   f'period {self.step_period} s (is it a lock-step robot? then set '
                   f'step_period to 0)')
        self.get_logger().error(f'episode {self._episode} step {pending.step}: {why} within '
                                f'{self.response_timeout} s; aborting the episode')
        self._pending = None
        self._ended = True
        self.engine.abort()
        s = self._status(self._episode, pending.step)
        s.state = s.previous_state = self.engine.state
        s.transition_distance = math.nan
        s.terminated = True
        s.outcome = int(Outcome.ABORTED)
        self._status_pub.publish(s)

    # ---- reset

    def _call_robot_reset(self, episode, seed):
        """The robot's answer to a reset, or None when none came within reset_timeout.

        A service whose side of discovery has not yet matched the engine's response reader
        drops its response (Fast DDS waits 100 ms for the match): while nothing at all has
        answered, the same request goes again every reset_retry seconds.  Robots answer a
        repeated request of an episode that has not stepped as they did the first (the sim
        node does; the bridge answers that a reset is in progress).  The first success is
        taken; failures count only once every request has answered.
        """
        answered = threading.Event()
        futures = []

        def send():
            future = self._reset_client.call_async(ResetRobot.Request(episode=episode, seed=seed))
            future.add_done_callback(lambda _: answered.set())
            futures.append(future)

        send()
        start = time.monotonic()
        while True:
            answered.clear()   # before looking: an answer after the look sets it again
            waited = time.monotonic() - start
            answers = [f.result() for f in futures if f.done()]
            success = next((a for a in answers if a is not None and a.success), None)
            if (success is not None or len(answers) == len(futures)
                    or waited >= self.reset_timeout):
                break
            wake = self.reset_timeout
            if not answers and self.reset_retry > 0.0:
                retry_at = len(futures) * self.reset_retry
                if waited >= retry_at:
                    self.get_logger().warning(
                        f'episode {episode}: /robot/reset has not answered in {waited:.1f} s; '
                        'sending the request again')
                    send()
                    continue
                wake = min(wake, retry_at)
            answered.wait(wake - waited)
        for f in futures:
            if not f.done():
                self._reset_client.remove_pending_request(f)
        if success is not None:
            return success
        return answers[0] if answers else None

    def _on_reset(self, request, response):
        if request.request_id:
            with self._lock:
                answered = self._answered_reset
            if answered is not None and answered[0] == request.request_id:
                # A resend by a caller that did not get the answer: the episode is not started
                # again (nor aborted, should its first steps have come in meanwhile).
                first = answered[1]
                response.success, response.message = first.success, first.message
                response.initial_status = first.initial_status
                self.get_logger().info(f'episode {request.episode}: reset request '
                                       f'{request.request_id:#x} resent, answered again')
                return response
        self._reset(request, response)
        if request.request_id:
            with self._lock:
                self._answered_reset = (request.request_id, response)
        return response

    def _reset(self, request, response):
        with self._lock:
            # Until the robot has reset, nothing of the old or the new episode is applied.
            self._episode = None
            self._ended = True
            self._pending = None
            self.engine.abort()
        if not self._reset_client.wait_for_service(timeout_sec=self.reset_timeout):
            response.success = False
            response.message = f'/robot/reset is not available after {self.reset_timeout} s'
            return response
        # A target published before the robot's subscription is matched would be lost and the
        # step would time out: wait for the match here, once per episode.
        deadline = time.monotonic() + self.reset_timeout
        while (self._target_pub.get_subscription_count() == 0
               and time.monotonic() < deadline):
            time.sleep(0.02)
        if self._target_pub.get_subscription_count() == 0:
            response.success = False
            response.message = 'nothing subscribes to /robot/target_pose'
            return response
        robot = self._call_robot_reset(request.episode, request.seed)
        if robot is None:
            response.success = False
            response.message = f'/robot/reset did not answer within {self.reset_timeout} s'
            return response
        if not robot.success:
            response.success = False
            response.message = f'/robot/reset failed: {robot.message}'
            return response
        state = robot.initial_state
        try:
            pose = pose_to_se3(state.tool_pose)
            scene = scene_from_state(state)
            with self._lock:
                evaluation = self.engine.reset(pose, scene)
                self._episode = request.episode
                self._ended = False
                self._expected_step = 0
                self._pose, self._scene = pose, scene
                self._last_state_key = (stamp_ns(state.header.stamp), state.step)
                self._reset_state_key = self._last_state_key
                if state.header.frame_id:
                    self._frame_id = state.header.frame_id
                s = self._status(request.episode, 0)
        except ValueError as exc:
            response.success = False
            response.message = f'robot initial state unusable: {exc}'
            return response
        s.state = s.previous_state = evaluation.state
        s.transition_distance = float(evaluation.transition_distance)
        s.observation = [float(v) for v in evaluation.observation]
        s.reward_term_names = list(self.engine.reward_names)
        s.reward_terms = [0.0] * len(self.engine.reward_names)
        response.success = True
        response.message = (f'episode {request.episode}: {robot.message}' if robot.message
                            else f'episode {request.episode} started')
        response.initial_status = s
        self.get_logger().info(f'episode {request.episode} started in state {evaluation.state} '
                               f'(distance {evaluation.transition_distance:.3f})')
        return response


def parse_args(argv):
    """Command line without the ROS arguments: only --help; settings are ROS parameters."""
    parser = argument_parser(
        'sct_core', 'sct_engine',
        'SCT engine node: /sct/action + /robot/state -> /robot/target_pose + /sct/status; '
        'serves /sct/reset_episode (forwarded to /robot/reset).', PARAMETERS)
    return parser.parse_args(argv)


def main(args=None):
    argv = sys.argv if args is None else args
    parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    code = 0
    try:
        node = SctEngineNode(argv)
        spin_with_reset_thread(node, node.reset_node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParamError as exc:  # an unknown or wrong-typed parameter: one line, nothing runs
        print(exc, file=sys.stderr)
        code = 2
    except ValueError as exc:  # a bad template or parameter value: nothing can run
        get_logger('sct_engine').fatal(str(exc))
        code = 1
    finally:
        if node is not None:
            node.reset_node.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        raise SystemExit(code)

if __name__ == '__main__':
    main()
