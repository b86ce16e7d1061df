"""sim node: the MuJoCo pouring simulation on the ROS graph.

    /robot/target_pose (geometry_msgs/PoseStamped) -> PouringSim -> /robot/state (RobotState)
    /robot/reset (sct_msgs/ResetRobot)                            -> /clock (rosgraph_msgs/Clock)
                                                                   -> /sct/episode_outcome

Modes (parameter ``mode``):

* ``lockstep``: every received target is one RL step (``ticks_per_step`` controller ticks),
  simulated as fast as the CPU allows; one RobotState answers it, with ``step`` incremented and
  ``target_stamp`` = the target's header.stamp.
* ``realtime``: the controller ticks on a steady wall-clock timer at the control rate with the
  latest target; a RobotState is published every tick, carrying the number of targets received
  (``step``) and the stamp of the latest one.  Each target is still interpolated over one
  step's duration (``ticks_per_step`` ticks, as in lock-step); the engine ends a step that
  long after it was planned (its ``step_period``, set by bringup and the launch file), so
  lock-step and real time run the same task.  While an ended episode waits for its judgment
  the same final state is published every tick.

/clock carries the simulated time (all episodes and the settling after each reset, never reset);
RobotState and EpisodeOutcome stamps use it.  When an event ends an episode the sim, as the
automatic judge (parameter ``judge``), publishes one EpisodeOutcome (source "sim"); a reset
before the end publishes OUTCOME_ABORTED for the cut episode.  After the end it answers targets
by holding: no physics runs until the next reset, so the judged outcome cannot change.

Targets that cannot be used (NaN, a frame other than ``base_frame``, out of reach with
``beyond_reach`` 'hold') are answered too (the arm holds its previous target) and the reason is
in RobotState.event_detail; with 'nearest' a target out of reach is moved into it, and the
detail says so.
"""
from __future__ import annotations

import array
import dataclasses
import sys
import threading

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock as ClockMsg
from sct_core.param_spec import Param, ParamError, argument_parser
from sct_core.ros_conversions import pose_to_se3, se3_to_pose
from sct_core.node_spin import spin_with_reset_thread
from sct_core.ros_params import declare_strict
from sct_msgs.msg import EpisodeOutcome, RobotState
from sct_msgs.srv import ResetRobot

from sct_sim.marker_msgs import ScenePublisher
from sct_sim.markers import SceneMarkers
from sct_sim.controller import ControllerParams
from sct_sim.pouring import PouringSim, SimParams
from sct_sim.safety_filter import iiwa14_geometry
from sct_sim.scene import ARM_JOINTS

_DEFAULTS = SimParams()
PARAMETERS = tuple(Param(*p) for p in (
    ('mode', 'lockstep', 'lockstep: one RL step per received target; realtime: tick at the '
                         'control rate on a wall-clock timer with the latest target'),
    ('seed', -1, 'seed of the scene randomisation at start-up (negative: from the OS)'),
    ('max_steps', _DEFAULTS.max_steps, 'steps after which an episode times out (0: no limit)'),
    ('ticks_per_step', _DEFAULTS.ticks_per_step, 'controller ticks (10 ms each) per RL step'),
    ('base_frame', 'base', 'frame_id of the robot base frame that poses are expressed in'),
    ('judge', True, 'publish /sct/episode_outcome when an episode ends (off when a person '
                    'judges with the operator node)'),
    ('clearance_filter', True, "guard the arm and the thermos's mount with the clearance "
                               "filter (off for the baseline conditions: "
                               "sct_sim.pouring.sim_params_for)"),
    ('beyond_reach', 'hold', "a target beyond the arm's reach: 'hold' refuses it and keeps the "
                             "previous one, 'nearest' goes to the nearest reachable pose "
                             "(bringup: nearest for the baseline conditions)"),
))


def parse_args(argv):
    return argument_parser('sct_sim', 'sim', __doc__, PARAMETERS).parse_args(argv)


def sim_time(seconds: float) -> Time:
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

def outcome_code(events) -> int:
    # Same order as sct_core's Events.outcome(): collision, spill, success, timeout.
    if events.collision:
        return EpisodeOutcome.OUTCOME_COLLISION
    if events.spill:
        return EpisodeOutcome.OUTCOME_SPILL
    if events.success:
        return EpisodeOutcome.OUTCOME_SUCCESS
    if events.timeout:
        return EpisodeOutcome.OUTCOME_TIMEOUT
    return EpisodeOutcome.OUTCOME_NONE

class SimNode(Node):
    """Holds the parameters, converts messages and calls PouringSim (see the module doc)."""

    def __init__(self, argv=None, **node_options):
        # node_options (rclpy Node keywords: context, cli_args, ...) let another process host
        # the node on its own executor (sct_learner.hosted).
        super().__init__('sim', **node_options)
        values = declare_strict(self, PARAMETERS, argv)
        self.mode = values['mode']
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"parameter mode must be 'lockstep' or 'realtime', "
                             f"got {self.mode!r}")
        seed = values['seed']
        self.base_frame = values['base_frame']
        self.judge = values['judge']
        params = SimParams(max_steps=values['max_steps'], ticks_per_step=values['ticks_per_step'],
                           controller=ControllerParams(beyond_reach=values['beyond_reach']))
        if not values['clearance_filter']:
            params = dataclasses.replace(params, clearance=None)
        rng = np.random.default_rng(seed if seed >= 0 else None)
        self.sim = PouringSim(params, rng)
        self.episode = None
        self.judged = True
        self.target_stamp = Time()
        self.targets_dropped = 0
        # (episode, seed) and answer of the last reset: a client that got no answer (a response
        # lost while DDS was still matching its reader) may send the same request again.
        self._last_reset = None

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.state_pub = self.create_publisher(RobotState, '/robot/state', qos)
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', qos)
        self.outcome_pub = self.create_publisher(EpisodeOutcome, '/sct/episode_outcome', qos)
        # Filled again for every published state (publish() serializes it at once).
        self._state = RobotState()
        self.create_subscription(PoseStamped, '/robot/target_pose', self._on_target, qos)
        # The reset service on a node of its own with its own thread (sct_core.node_spin), so
        # the stepping path runs on the events executor; the lock keeps a reset and a step (or
        # a real-time tick) from touching the sim at the same time.
        self._lock = threading.Lock()
        self.reset_node = rclpy.create_node('sim_reset', context=self.context)
        self.reset_node.create_service(ResetRobot, '/robot/reset', self._on_reset)
        # The scene in 3-D (/scene/markers), drawn once per RL step of simulated time.
        self.markers = ScenePublisher(self, SceneMarkers(
            self.sim.kinematics, iiwa14_geometry(self.sim.kinematics), self.sim.obstacles),
            self.base_frame)
        self.markers_time = -1.0
        if self.mode == 'realtime':
            self.create_timer(1.0 / params.control_rate, self._on_tick,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'mode {self.mode}, {params.ticks_per_step} ticks of '
            f'{1000.0 / params.control_rate:.0f} ms per step, physics '
            f'{params.timestep * 1000:.1f} ms, max_steps {params.max_steps}, judge '
            f'{self.judge}; waiting for /robot/reset')

    # -------------------------------------------------------------- messages out
    def _state_msg(self, obs, msg: RobotState | None = None) -> RobotState:
        """The RobotState of `obs`, filled into `msg` when given (its names and pose objects
        are kept while the scene's names stay the same: a step rebuilds no message)."""
        msg = RobotState() if msg is None else msg
        msg.header.stamp = sim_time(self.sim.total_time)
        msg.header.frame_id = self.base_frame
        msg.episode = self.episode
        msg.step = obs.step
        msg.target_stamp = self.target_stamp
        se3_to_pose(obs.tool_pose, msg.tool_pose)
        names = list(obs.scene)
        if names != msg.object_names:
            msg.object_names = names
            msg.object_poses = [se3_to_pose(p) for p in obs.scene.values()]
        else:
            for p, pose in zip(obs.scene.values(), msg.object_poses):
                se3_to_pose(p, pose)
        js = msg.joint_state
        js.header = msg.header
        if not js.name:
            js.name = list(ARM_JOINTS)
        # array.array: taken by the message as it is, no per-element checks.
        js.position = array.array('d', obs.q)
        js.velocity = array.array('d', obs.dq)
        js.effort = array.array('d', obs.tau)
        ev = obs.events
        msg.collision, msg.spill = bool(ev.collision), bool(ev.spill)
        msg.success, msg.timeout = bool(ev.success), bool(ev.timeout)
        msg.event_detail = obs.detail
        return msg

    def _publish(self, obs, fresh: bool = False) -> RobotState:
        """Publish the state of `obs` (and the clock, markers, outcome); returns the message,
        a new one when `fresh` (one that is kept), else the node's reused one."""
        msg = self._state_msg(obs, None if fresh else self._state)
        if self.clock_pub.get_subscription_count():
            self.clock_pub.publish(ClockMsg(clock=msg.header.stamp))
        self.state_pub.publish(msg)
        if self.sim.total_time - self.markers_time >= self.sim.params.step_duration - 1e-9:
            self.markers_time = self.sim.total_time
            self.markers.publish(msg.header.stamp, obs.q, obs.scene.get('mug_tip'))
        if obs.done and not self.judged:
            self._publish_outcome(outcome_code(obs.events), obs.detail, obs.step)
        return msg

    def _publish_outcome(self, code: int, note: str, steps: int) -> None:
        self.judged = True
        if not self.judge:
            return
        out = EpisodeOutcome(episode=self.episode, outcome=code, source='sim', note=note,
                             steps=steps)
        out.header.stamp = sim_time(self.sim.total_time)
        out.header.frame_id = self.base_frame
        self.outcome_pub.publish(out)
        self.get_logger().info(f'episode {self.episode} ended after {steps} steps: '
                               f'outcome {code} ({note})')

    # -------------------------------------------------------------- messages in
    def _target(self, msg):
        """The target as SE3, or (None, reason) when it cannot be used."""
        frame = msg.header.frame_id
        if frame and frame != self.base_frame:
            return None, f'target in frame {frame!r}, expected {self.base_frame!r}'
        try:
            pose = pose_to_se3(msg.pose)
        except ValueError as exc:
            return None, f'target rejected: {exc}'
        return pose, ''

    def _on_target(self, msg):
        with self._lock:
            self._step_to(msg)

    def _step_to(self, msg):
        if self.episode is None:
            self.targets_dropped += 1
            self.get_logger().warning('target before the first /robot/reset: dropped',
                                      throttle_duration_sec=5.0)
            return
        pose, reason = self._target(msg)
        self.target_stamp = msg.header.stamp
        self.markers.set_target(pose)
        try:
            check = self.sim.begin_step(pose)
        except ValueError as exc:  # e.g. a quaternion that is not a rotation
            reason = f'target rejected: {exc}'
            check = self.sim.begin_step(None)
        if reason:
            self.get_logger().warning(reason, throttle_duration_sec=2.0)
        elif check.reason:
            # Outside the arm's reach shell: exploration at the edge of the workspace, not a
            # fault.  The arm holds (or goes to the nearest reachable pose), and the state's
            # event detail tells the engine which.
            self.get_logger().info(check.reason, throttle_duration_sec=2.0)
        if self.mode == 'lockstep':
            obs = self.sim.advance(self.sim.params.ticks_per_step)
            if reason:
                obs.detail = '; '.join(d for d in (obs.detail, reason) if d)
            self._publish(obs)

    def _on_tick(self):
        with self._lock:
            if self.episode is None:
                return
            self._publish(self.sim.advance(1))

    def _on_reset(self, request, response):
        with self._lock:
            return self._reset(request, response)

    def _reset(self, request, response):
        key = (int(request.episode), int(request.seed))
        if (self._last_reset is not None and self._last_reset[0] == key and not self.judged
                and self.episode == key[0] and self.sim.step_count == 0):
            # The same request again before the episode's first step: answered as before, the
            # episode is not started twice (and not reported as aborted).
            first = self._last_reset[1]
            response.success, response.message = first.success, first.message
            response.initial_state = first.initial_state
            self.get_logger().info(f'episode {self.episode}: reset request repeated, answered '
                                   'again')
            return response
        if self.episode is not None and not self.judged:
            self._publish_outcome(EpisodeOutcome.OUTCOME_ABORTED,
                                  f'reset to episode {request.episode} before the end',
                                  self.sim.step_count)
        try:
            obs = self.sim.reset(seed=None if request.seed < 0 else int(request.seed))
        except ValueError as exc:
            response.success = False
            response.message = f'reset failed: {exc}'
            self.get_logger().error(response.message)
            return response
        if self.sim.scene_redraws:
            self.get_logger().warning(
                f'episode {request.episode}: scene drawn {self.sim.scene_redraws + 1} times, '
                'the arm could not reach the thermos start of the earlier draws')
        self.episode = int(request.episode)
        self.judged = False
        self.target_stamp = Time()
        self.markers.reset()
        self.markers_time = -1.0
        state = self._publish(obs, fresh=True)
        mug = obs.scene['mug_tip'].translation
        tip = obs.tool_pose.translation
        response.success = True
        response.message = (f'mug tip at ({mug[0]:.3f}, {mug[1]:.3f}, {mug[2]:.3f}), '
                            f'thermos tip at ({tip[0]:.3f}, {tip[1]:.3f}, {tip[2]:.3f})')
        response.initial_state = state
        self._last_reset = (key, response)
        self.get_logger().info(f'episode {self.episode}: {response.message}')
        return response


def main(args=None):
    argv = sys.argv if args is None else args
    parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        node = SimNode(argv)
        spin_with_reset_thread(node, node.reset_node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParamError as exc:  # an unknown or wrong-typed parameter: one line, nothing runs
        print(exc, file=sys.stderr)
        raise SystemExit(2)
    except ValueError as exc:  # a bad parameter: nothing can run
        get_logger('sim').fatal(str(exc))
        raise SystemExit(1)
    finally:
        if node is not None:
            node.reset_node.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
