"""`ros2 run sct_sim sara_bridge`: the real-robot side of the graph, with its own safety layer.

Topics and services (names are parameters where a robot may need others):

* in  ``/joint_states`` (sensor_msgs/JointState, from the robot driver): the tool pose is computed
  from it with pinocchio (:mod:`sct_sim.bridge.bridge_kinematics`);
* out ``/robot/state`` (sct_msgs/RobotState) at the control rate: episode, step (targets received
  in this episode), target_stamp (header stamp of the last target taken over), tool pose, the
  scene frames from parameters (the mug pose is fixed and known on the real robot), the joint
  state, and event flags all False (a person judges real episodes: the operator node);
* in  ``/robot/target_pose`` (geometry_msgs/PoseStamped, from sct_engine);
* out ``<controller>/target_frame`` (geometry_msgs/PoseStamped, frame_id = base frame) at the
  control rate: the target after the safety layer (:mod:`sct_sim.bridge.bridge_safety`), the
  convention of ros2_control Cartesian controllers;
* ``~/estop`` and ``~/reset_estop`` (std_srvs/Trigger): latch and release the e-stop;
* ``/robot/reset`` (sct_msgs/ResetRobot): moves the tool slowly to the home pose, then waits for
  ``/robot/confirm_scene_reset`` (std_srvs/Trigger, called by the operator node when the person
  has put the scene back) before it answers;
* out ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): mode and counts of every intervention.

The safety layer includes the clearance filter of the simulation's controller
(:mod:`sct_sim.safety_filter`): each forwarded step is checked, through the joint configuration
it leads to from the measured joints, against the table and the mug (parameters ``table_*``,
``mug_*``, ``floor_height`` and the ``clearance_mug_frame`` pose of ``object_poses``); a step
that would come closer than ``clearance_margin`` is shortened or held.  RobotState.event_detail
then says so, and /diagnostics counts it.

The safety timing (control period, watchdog) runs on the steady clock: it does not depend on
/clock.  Message stamps use the node clock (use_sim_time is honoured).
"""
from __future__ import annotations

import dataclasses
import sys
import threading
import time
from typing import Optional

import numpy as np
import pinocchio as pin
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.utilities import remove_ros_args
from sct_msgs.msg import RobotState
from sct_msgs.srv import ResetRobot
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from sct_core.msg_poses import xyzquat_to_se3
from sct_core.param_spec import ParamError, argument_parser, dataclass_params
from sct_core.ros_params import declare_strict
from sct_core.ros_shutdown import spin_until_shutdown
from sct_core.ros_conversions import pose_to_se3, se3_to_pose
from sct_sim.bridge.bridge_kinematics import KinematicsParams, ToolKinematics, robot_geometry
from sct_sim.bridge.bridge_safety import (CommandClearance, SafetyFilter, SafetyParams, in_box,
                                          pose_distance)
from sct_sim.marker_msgs import ScenePublisher
from sct_sim.markers import SceneMarkers
from sct_sim.safety_filter import ClearanceFilter, ClearanceParams, SceneObstacles

#: Seconds between two /scene/markers (a viewer needs no more than 10 Hz).
MARKER_PERIOD = 0.1

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
DIAGNOSTIC_NAME = 'sara_bridge: safety'
#: List parameters that hold names (the others hold numbers).
STRING_LISTS = ('object_names', 'joint_names', 'clearance_unguarded')


@dataclasses.dataclass
class BridgeParams:
    """Topics, rates and the reset behaviour of the bridge (safety limits: SafetyParams)."""

    control_rate: float = 100.0
    """Rate (Hz) of the forwarded targets and of /robot/state."""
    joint_states_topic: str = '/joint_states'
    """JointState topic of the robot driver."""
    controller: str = '/cartesian_motion_controller'
    """Name of the Cartesian controller; targets go to <controller>/target_frame."""
    target_topic: str = ''
    """Explicit output topic; empty: <controller>/target_frame."""
    base_frame: str = 'base'
    """frame_id of the forwarded targets and of /robot/state (the robot base frame)."""
    object_names: tuple = ('mug_tip',)
    """Names of the fixed scene frames reported in /robot/state."""
    object_poses: tuple = (0.72, 0.0, 0.095, 0.0, 0.0, 0.0, 1.0)
    """Their poses in the base frame, 7 values each (x y z qx qy qz qw); the default is the
    mug of the simulated scene (sim_driver)."""
    home_pose: tuple = ()
    """Tool pose /robot/reset moves to (x y z qx qy qz qw); empty: the pose measured first."""
    home_speed: float = 0.05
    """Speed of the move to the home pose (m/s)."""
    home_angular_speed: float = 0.2
    """Angular speed of the move to the home pose (rad/s)."""
    home_tolerance: float = 0.005
    """Measured tool position within this distance (m) of home counts as arrived."""
    home_angular_tolerance: float = 0.02
    """... and orientation within this angle (rad)."""
    home_timeout: float = 60.0
    """Seconds the move home may take before /robot/reset fails."""
    confirm_reset: bool = True
    """After the move home, wait for /robot/confirm_scene_reset before answering /robot/reset."""
    confirm_timeout: float = 0.0
    """Seconds to wait for that confirmation; 0 = as long as it takes."""
    joint_state_timeout: float = 0.5
    """Joint states older than this (s) stop the motion (hold) until fresh ones arrive."""
    diagnostics_rate: float = 2.0
    """Rate (Hz) of /diagnostics."""
    clearance_filter: bool = True
    """Check every step's predicted joint configuration against the table and the mug
    (ClearanceParams as clearance_*, the scene as table_*, mug_*, floor_*)."""
    clearance_mug_frame: str = 'mug_tip'
    """Name in object_names of the mug tip (rim centre, z up) that places the mug; empty:
    no mug."""


#: The dataclasses read from ROS parameters: (class, prefix of the parameter names, fields that
#: are not parameters of the bridge).
PARAMETER_GROUPS = (
    (BridgeParams, '', ()),
    (SafetyParams, '', ()),
    (KinematicsParams, '', ()),
    (ClearanceParams, 'clearance_', ()),
    (SceneObstacles, '', ()),
)


def _parameters() -> tuple:
    out = []
    for cls, prefix, skip in PARAMETER_GROUPS:
        kinds = {f.name: 'str_list' if prefix + f.name in STRING_LISTS else 'float_list'
                 for f in dataclasses.fields(cls) if isinstance(f.default, (tuple, list))}
        out += dataclass_params(cls, prefix, kinds, skip)
    return tuple(out)


#: Every parameter of the bridge: declared, checked and listed by --help from this one list.
PARAMETERS = _parameters()


def parameter_defaults() -> dict:
    """{parameter name: default} of every bridge parameter."""
    return {p.name: p.default for p in PARAMETERS}


def _flat_poses(values, count: int, what: str):
    values = [float(v) for v in values]
    if len(values) != 7 * count:
        raise ValueError(f'{what} needs 7 values (x y z qx qy qz qw) per pose, {7 * count} in '
                         f'all, got {len(values)}')
    return [xyzquat_to_se3(*values[7 * i:7 * i + 7]) for i in range(count)]


@dataclasses.dataclass
class _ResetJob:
    """A /robot/reset in progress: advanced by the control thread, awaited by the service."""

    episode: int
    seed: int
    deadline: float
    confirm_since: float = 0.0
    done: threading.Event = dataclasses.field(default_factory=threading.Event)
    result: tuple = (False, 'not finished', None)


class SaraBridge(Node):
    """Thin node: messages and parameters around SafetyFilter and ToolKinematics."""

    def __init__(self, argv=None):
        super().__init__('sara_bridge')
        self._values = declare_strict(self, PARAMETERS, argv)
        self.params = self._read(BridgeParams)
        self.safety_params = self._read(SafetyParams)
        self.kin_params = self._read(KinematicsParams)
        p = self.params
        if not p.control_rate > 0:
            raise ValueError(f'control_rate must be > 0, got {p.control_rate}')
        self.period = 1.0 / p.control_rate
        self.clearance_params = self._read(ClearanceParams)
        self.obstacles = self._read(SceneObstacles)
        self.kinematics = ToolKinematics.from_params(self.kin_params)
        self.scene = list(zip(p.object_names, _flat_poses(p.object_poses, len(p.object_names),
                                                          'object_poses')))
        self.clearance = self._clearance() if p.clearance_filter else None
        self.filter = SafetyFilter(self.safety_params, self.clearance)
        self.home = _flat_poses(p.home_pose, 1, 'home_pose')[0] if len(p.home_pose) else None
        if self.home is not None and not in_box(self.home.translation, self.safety_params):
            raise ValueError(f'home_pose {list(p.home_pose)} lies outside the workspace box')
        # Guards the state shared by the control thread and the /robot/reset thread.
        self.lock = threading.RLock()
        self.measured = None            # latest tool pose
        self.q_measured = None          # latest joint positions (model order)
        self.measured_at: Optional[float] = None
        self._clearance_acting = False
        self.joint_state: Optional[JointState] = None
        self.episode = 0
        self.step = 0
        self.target_stamp = TimeMsg()
        self.mode = 'starting'          # running | homing | confirming | starting
        self._job: Optional[_ResetJob] = None
        self.reason = ''
        self.kinematics_errors = 0
        self.targets_dropped_reset = 0
        self._last_mode = None
        self._last_stale = False
        self.ticks = 0
        self._rate_mark = (time.monotonic(), 0)
        self.measured_rate = 0.0

        topic = p.target_topic or (p.controller.rstrip('/') + '/target_frame')
        if not topic.startswith('/'):
            topic = '/' + topic
        self.target_topic = topic
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.cmd_pub = self.create_publisher(PoseStamped, topic, QOS)
        self.state_pub = self.create_publisher(RobotState, '/robot/state', QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self.create_subscription(JointState, p.joint_states_topic, self._on_joint_state,
                                 qos_profile_sensor_data)
        # Every target is taken and counted (offered, refused or accepted): a bounded queue
        # would drop the excess of a burst before the safety layer saw it.
        self.create_subscription(PoseStamped, '/robot/target_pose', self._on_target,
                                 QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                            reliability=ReliabilityPolicy.RELIABLE))
        self.create_service(Trigger, '~/estop', self._on_estop)
        self.create_service(Trigger, '~/reset_estop', self._on_reset_estop)
        self.create_service(Trigger, '/robot/confirm_scene_reset', self._on_confirm)
        # /robot/reset waits (for the move home and the person) on a node of its own, spun on
        # its own thread, so that this node's executor keeps the control period running.
        self.reset_node = rclpy.create_node('sara_bridge_reset', context=self.context)
        self.reset_node.create_service(ResetRobot, '/robot/reset', self._on_reset)
        self.create_timer(self.period, self._on_control, clock=steady)
        # The scene in 3-D (/scene/markers) at 10 Hz: the robot from its joint states, the
        # scene of the parameters, the target and the SCT state.
        model = self.kinematics.model
        self.markers = ScenePublisher(self, SceneMarkers(
            model, robot_geometry(self.kin_params.robot_model, model), self.obstacles),
            p.base_frame)
        self.create_timer(MARKER_PERIOD, self._publish_markers, clock=steady)
        self.create_timer(1.0 / p.diagnostics_rate, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f'sara_bridge: {p.joint_states_topic} -> /robot/state, /robot/target_pose -> '
            f'{topic} at {p.control_rate:g} Hz; box {list(self.safety_params.box_min)} .. '
            f'{list(self.safety_params.box_max)}, at most '
            f'{self.safety_params.max_translation:g} m and {self.safety_params.max_rotation:g} '
            f'rad per period, watchdog {self.safety_params.watchdog_timeout:g} s; tool frame '
            f'{self.kinematics.tip_frame!r} of {self.kin_params.robot_model!r}; '
            + (f'clearance filter: {", ".join(self.clearance.filter.link_names)} kept '
               f'{self.clearance_params.margin * 1000:g} mm from '
               f'{", ".join(self.clearance.filter.obstacle_names)}'
               if self.clearance is not None else 'clearance filter off'))

    def _clearance(self) -> CommandClearance:
        """The clearance check of commands: robot shapes, the scene from the parameters."""
        model = self.kinematics.model
        clearance = ClearanceFilter(model, robot_geometry(self.kin_params.robot_model, model),
                                    self.obstacles, self.clearance_params, period=self.period)
        frame = self.params.clearance_mug_frame
        if frame:
            poses = dict(self.scene)
            if frame not in poses:
                raise ValueError(f'clearance_mug_frame {frame!r} is not in object_names '
                                 f'{list(poses)}')
            clearance.set_mug_tip(poses[frame])
        else:
            # No mug: park it far below the floor, where nothing reaches it.
            clearance.set_mug_pose(pin.SE3(np.eye(3), np.array([0.0, 0.0, -100.0])))
        return CommandClearance(self.kinematics, clearance)

    # ------------------------------------------------------------------ parameters
    def _read(self, cls):
        """The dataclass `cls` from the checked parameters (PARAMETER_GROUPS: name prefixes)."""
        prefix, skip = next((pre, sk) for c, pre, sk in PARAMETER_GROUPS if c is cls)
        values = {f.name: self._values[prefix + f.name] for f in dataclasses.fields(cls)
                  if f.name not in skip}
        try:
            return cls(**values)
        except ValueError as exc:
            raise ValueError(f'parameters of {cls.__name__}: {exc}') from exc

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg: JointState):
        try:
            q = self.kinematics.configuration(msg.name, msg.position)
            pose = self.kinematics.tool_pose(q)
        except ValueError as exc:
            self.kinematics_errors += 1
            self.get_logger().error(f'joint state not usable: {exc}',
                                    throttle_duration_sec=2.0)
            return
        with self.lock:
            self.measured = pose
            self.q_measured = q
            self.measured_at = time.monotonic()
            self.joint_state = msg
            if not self.filter.has_anchor and not self.filter.estop_latched:
                if self.filter.set_anchor(pose):
                    if self.home is None:
                        self.home = pose.copy()
                    self.mode = 'running'
                    self.get_logger().info(
                        f'first joint state: tool at {pose.translation.round(4).tolist()}; '
                        'forwarding targets')
                else:
                    self.reason = (f'tool at {pose.translation.round(3).tolist()} is outside '
                                   'the workspace box: nothing is forwarded')
                    self.get_logger().error(self.reason, throttle_duration_sec=5.0)

    def _stale(self, now: float) -> bool:
        return self.measured_at is None or \
            now - self.measured_at > self.params.joint_state_timeout

    def _on_target(self, msg: PoseStamped):
        now = time.monotonic()
        with self.lock:
            if self.mode != 'running':
                self.filter.refuse()
                self.targets_dropped_reset += 1
                return
            if msg.header.frame_id != self.params.base_frame:  # an empty frame_id too
                self.filter.refuse()
                self.get_logger().warning(
                    f'target in frame {msg.header.frame_id!r} refused: expected '
                    f'{self.params.base_frame!r}', throttle_duration_sec=2.0)
                return
            if self._stale(now):
                self.filter.refuse()
                self.get_logger().warning('target refused: no fresh joint state',
                                          throttle_duration_sec=2.0)
                return
            try:
                target = pose_to_se3(msg.pose)
            except ValueError:
                # NaN / inf / zero quaternion: the conversion refuses it; count it as such.
                self.filter.counts.targets_offered += 1
                self.filter.counts.rejected_nonfinite += 1
                self.get_logger().warning('target with non-finite values refused',
                                          throttle_duration_sec=2.0)
                return
            accepted, why = self.filter.offer(target, now)
            if not accepted:
                self.get_logger().warning(f'target refused: {why}', throttle_duration_sec=2.0)
                return
            self.markers.set_target(target)
            if msg.header.stamp != self.target_stamp:
                self.step += 1
            self.target_stamp = msg.header.stamp

    def _publish_markers(self):
        with self.lock:
            q = self.q_measured
            stale = self._stale(time.monotonic())
        if q is None or stale:
            return
        frame = self.params.clearance_mug_frame
        self.markers.publish(self.get_clock().now().to_msg(), q,
                             dict(self.scene).get(frame) if frame else None)

    # ------------------------------------------------------------------ control period
    def _on_control(self):
        now = time.monotonic()
        with self.lock:
            self.ticks += 1
            stale = self._stale(now)
            if stale != self._last_stale and self.filter.has_anchor:
                self._last_stale = stale
                if stale:
                    self.get_logger().error('joint states stopped: holding the pose')
                else:
                    self.get_logger().info('joint states are back')
            if stale:
                self.filter.hold()
            if self._job is not None:
                self._advance_reset(now)
            command = self.filter.tick(now, None if stale else self.q_measured)
            report = self.filter.clearance_report
            if report.active != self._clearance_acting:
                self._clearance_acting = report.active
                if report.active:
                    self.get_logger().warning(report.describe(), throttle_duration_sec=2.0)
            if command.mode != self._last_mode:
                self._last_mode = command.mode
                self._publish_diagnostics()
            if command.pose is not None:
                out = PoseStamped()
                out.header.stamp = self.get_clock().now().to_msg()
                out.header.frame_id = self.params.base_frame
                se3_to_pose(command.pose, out.pose)
                self.cmd_pub.publish(out)
            if self.measured is not None and not stale:
                self.state_pub.publish(self._robot_state())

    def _robot_state(self) -> RobotState:
        msg = RobotState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.params.base_frame
        msg.episode = self.episode
        msg.step = self.step
        msg.target_stamp = self.target_stamp
        se3_to_pose(self.measured, msg.tool_pose)
        msg.object_names = [name for name, _ in self.scene]
        msg.object_poses = [se3_to_pose(pose) for _, pose in self.scene]
        if self.joint_state is not None:
            msg.joint_state = self.joint_state
        msg.collision = msg.spill = msg.success = msg.timeout = False
        # No event flags on the real robot; the detail says when the clearance filter acted.
        msg.event_detail = self.filter.clearance_report.describe()
        return msg

    # ------------------------------------------------------------------ services
    def _on_estop(self, request, response):
        with self.lock:
            self.filter.estop('service call')
            if self._job is not None:
                self._finish_reset(False, 'e-stop latched during the reset')
        self.get_logger().error('E-STOP latched: holding the pose until ~/reset_estop')
        self._publish_diagnostics()
        response.success = True
        response.message = 'e-stop latched: motion blocked until ~/reset_estop'
        return response

    def _on_reset_estop(self, request, response):
        with self.lock:
            now = time.monotonic()
            measured = None if self._stale(now) else self.measured
            if measured is None and self.filter.estop_latched:
                response.success, response.message = False, 'no fresh joint state: not reset'
                return response
            response.success, response.message = self.filter.reset_estop(measured, now)
        if response.success:
            self.get_logger().warning('e-stop reset: targets are forwarded again')
        self._publish_diagnostics()
        return response

    def _on_confirm(self, request, response):
        with self.lock:
            waiting = self._job is not None and self.mode == 'confirming'
            if waiting:
                self._finish_reset(True, '')
        response.success = waiting
        response.message = ('scene reset confirmed' if waiting else
                            f'no reset is waiting for confirmation (bridge is {self.mode})')
        return response

    def _on_reset(self, request, response):
        """Move home slowly, wait for the confirmation, answer.

        Runs on the reset node's own thread and only waits there: the control period, the
        e-stop and the confirmation are served meanwhile by the main executor.
        """
        p = self.params
        with self.lock:
            failure = None
            if self.filter.estop_latched:
                failure = 'e-stop latched: call ~/reset_estop first'
            elif self.home is None or not self.filter.has_anchor:
                failure = 'no usable joint state yet'
            elif self._job is not None:
                failure = f'a reset (episode {self._job.episode}) is already in progress'
            if failure is None:
                now = time.monotonic()
                self._job = _ResetJob(request.episode, request.seed, now + p.home_timeout)
                self.mode = 'homing'
                self.filter.set_motion_limits(p.home_speed * self.period,
                                              p.home_angular_speed * self.period)
                self.filter.set_goal(self.home, now)
                job = self._job
        if failure is not None:
            self.get_logger().error(f'/robot/reset of episode {request.episode} refused: '
                                    f'{failure}')
            response.success, response.message = False, failure
            return response
        self.get_logger().info(f'episode {request.episode}: moving home slowly')
        self._publish_diagnostics()
        while not job.done.wait(0.05):
            if not self.context.ok():
                response.success, response.message = False, 'shutting down'
                return response
        with self.lock:
            success, message, state = job.result
        response.success, response.message = success, message
        if state is not None:
            response.initial_state = state
        return response

    def _advance_reset(self, now: float) -> None:
        """Called every control period while a reset runs."""
        job, p = self._job, self.params
        if self.mode == 'homing':
            self.filter.last_target_time = now  # the bridge's own goal: keep it alive
            if self.filter.at_goal() and self.measured is not None and \
                    self._near_home(self.measured):
                self.filter.set_motion_limits()
                self.filter.hold()
                if not p.confirm_reset:
                    return self._finish_reset(True, '')
                self.mode = 'confirming'
                job.confirm_since = now
                self.get_logger().warning(
                    f'episode {job.episode}: robot at home. Put the scene back, then confirm '
                    '(operator key r, or call /robot/confirm_scene_reset)')
                self._publish_diagnostics()
            elif now > job.deadline:
                self._finish_reset(False, f'home not reached within {p.home_timeout:g} s')
        elif self.mode == 'confirming' and p.confirm_timeout and \
                now - job.confirm_since > p.confirm_timeout:
            self._finish_reset(False, f'scene reset not confirmed within '
                                      f'{p.confirm_timeout:g} s')

    def _finish_reset(self, success: bool, message: str) -> None:
        job, self._job = self._job, None
        self.filter.set_motion_limits()
        self.filter.hold()
        state = None
        if success:
            self.episode = job.episode
            self.step = 0
            self.target_stamp = TimeMsg()
            note = '' if job.seed < 0 else f' (seed {job.seed} ignored: the real scene is ' \
                                           'set up by hand)'
            message = f'episode {job.episode}: robot at home, scene confirmed{note}'
            state = self._robot_state() if self.measured is not None else None
            self.get_logger().info(message)
        else:
            self.get_logger().error(f'/robot/reset of episode {job.episode} failed: {message}')
        self.mode = 'running'
        job.result = (success, message, state)
        job.done.set()
        self._publish_diagnostics()

    def _near_home(self, pose) -> bool:
        dt, dr = pose_distance(pose, self.home)
        return dt <= self.params.home_tolerance and dr <= self.params.home_angular_tolerance

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self):
        with self.lock:
            status = DiagnosticStatus()
            status.name = DIAGNOSTIC_NAME
            status.hardware_id = self.kin_params.robot_model
            now = time.monotonic()
            stale = self._stale(now)
            mark_time, mark_ticks = self._rate_mark
            if now - mark_time >= 0.5:
                self.measured_rate = (self.ticks - mark_ticks) / (now - mark_time)
                self._rate_mark = (now, self.ticks)
            if self.filter.estop_latched:
                status.level = DiagnosticStatus.ERROR
                status.message = f'E-STOP latched ({self.filter.estop_reason})'
            elif not self.filter.has_anchor:
                status.level = DiagnosticStatus.ERROR
                status.message = self.reason or 'no joint state yet: nothing is forwarded'
            elif stale:
                status.level = DiagnosticStatus.ERROR
                status.message = 'joint states stopped: holding'
            elif self.mode == 'confirming':
                status.level = DiagnosticStatus.WARN
                status.message = 'robot at home: reset the scene, then confirm'
            elif self.mode == 'homing':
                status.level = DiagnosticStatus.OK
                status.message = 'moving home'
            elif self.filter.watchdog_expired:
                status.level = DiagnosticStatus.WARN
                status.message = 'watchdog: targets stopped, holding the last safe pose'
            elif self.filter.clearance_report.active:
                status.level = DiagnosticStatus.WARN
                status.message = self.filter.clearance_report.describe()
            else:
                status.level = DiagnosticStatus.OK
                status.message = f'running ({self._last_mode or "idle"})'
            values = {'mode': self.mode, 'command': self._last_mode or '',
                      'episode': self.episode, 'step': self.step,
                      'control_rate_measured': f'{self.measured_rate:.1f}',
                      'estop_latched': self.filter.estop_latched,
                      'kinematics_errors': self.kinematics_errors,
                      'targets_dropped_during_reset': self.targets_dropped_reset,
                      'clearance_filter': self.clearance is not None,
                      'clearance_m': (f'{self.clearance.filter.min_distance:.4f}'
                                      if self.clearance is not None else ''),
                      **self.filter.counts.as_dict()}
            status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
            msg = DiagnosticArray()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.status = [status]
        self.diag_pub.publish(msg)


def parse_args(argv):
    return argument_parser(
        'sct_sim', 'sara_bridge',
        'Hardware bridge for a 7-DoF arm with a Cartesian controller: /joint_states -> '
        '/robot/state, /robot/target_pose -> <controller>/target_frame through a safety layer '
        '(workspace box, per-period limits, NaN rejection, watchdog, e-stop ~/estop '
        '~/reset_estop), /robot/reset with operator confirmation (/robot/confirm_scene_reset), '
        '/diagnostics. See config/bridge.yaml and docs/real-robot.md.',
        PARAMETERS).parse_args(argv)


def _spin(executor) -> None:
    spin_until_shutdown(executor.spin)


def main(argv=None):
    argv = sys.argv if argv is None else argv
    parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    code = 0
    reset_executor = SingleThreadedExecutor()
    reset_thread = None
    try:
        node = SaraBridge(argv)
        reset_executor.add_node(node.reset_node)
        reset_thread = threading.Thread(target=_spin, args=(reset_executor,), daemon=True)
        reset_thread.start()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_until_shutdown(executor.spin)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        print(exc if isinstance(exc, ParamError) else f'sara_bridge: {exc}', file=sys.stderr)
        code = 2
    finally:
        reset_executor.shutdown(timeout_sec=2.0)
        if reset_thread is not None:
            reset_thread.join(2.0)
        if node is not None:
            node.reset_node.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
