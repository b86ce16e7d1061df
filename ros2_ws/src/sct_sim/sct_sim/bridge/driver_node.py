"""`ros2 run sct_sim sim_driver`: the pouring simulation posing as a real robot's driver.

A double of a real arm for testing the hardware path end to end with real physics: it speaks
the interface of a ros2_control robot with a Cartesian controller, not the sim's RL interface.

* out ``/joint_states`` (sensor_msgs/JointState) at the control rate: measured joint positions,
  velocities and torques of the simulated iiwa 14;
* in  ``<controller>/target_frame`` (geometry_msgs/PoseStamped, base frame): the Cartesian
  target of the thermos tip, followed by the sim's Cartesian controller (speed-limited, targets
  out of reach refused) in real time, one controller tick per control period;
* ``~/reset_scene`` (std_srvs/Trigger): puts the scene back to its start (balls in the thermos,
  the arm at its start pose), which is what the person at a real robot does by hand before
  confirming the scene reset.

The scene comes from ``sct_sim.pouring.PouringSim.reset(seed)`` with parameter ``seed``; with
``fixed_mug`` (default) the mug stands at the centre of the sim's mug area, as a real mug whose
pose is measured once.  There is no automatic judge: no event flags, no episode outcome.

The sim's controller keeps its clearance filter (:mod:`sct_sim.safety_filter`, parameter
``clearance_filter``, default true): a robot controller with collision checking of its own.  Off,
the double drives wherever it is commanded, so that only the bridge's filter guards the arm.
"""
from __future__ import annotations

import dataclasses
import sys
import time

import mujoco
import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from sct_core.param_spec import Param, ParamError, argument_parser
from sct_core.ros_conversions import pose_to_se3
from sct_core.ros_params import declare_strict
from sct_core.ros_shutdown import spin_until_shutdown
from sct_sim import scene as scene_mod
from sct_sim.pouring import PouringSim, SimParams

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)


def driver_sim_params(fixed_mug: bool = True, control_rate: float = 100.0,
                      clearance_filter: bool = True) -> SimParams:
    """SimParams of the driver double (no step limit; the mug at the centre when fixed; the
    controller's clearance filter on or off)."""
    params = SimParams(control_rate=control_rate, max_steps=0)
    if fixed_mug:
        params = dataclasses.replace(params, mug_range=(0.0, 0.0))
    if not clearance_filter:
        params = dataclasses.replace(params, clearance=None)
    return params


class DriverDouble:
    """Continuous physics under a Cartesian target, one controller tick at a time (ROS-free).

    Unlike ``PouringSim.step`` it never stops at an episode event: a real arm keeps moving after
    a ball fell out, so the double keeps the physics running.
    """

    def __init__(self, params: SimParams, seed: int):
        self.sim = PouringSim(params)
        self.seed = int(seed)
        self.reset_scene()

    def reset_scene(self):
        """Scene, balls and arm back to the start of the seed's scene."""
        obs = self.sim.reset(seed=self.seed)
        self.start_pose = obs.tool_pose
        self.mug_tip = obs.scene[scene_mod.MUG_TIP_SITE]
        return obs

    def set_target(self, target):
        """Command a tool pose; returns the controller's TargetCheck (ValueError for NaN)."""
        return self.sim.controller.set_target(target)

    def tick(self):
        """One controller tick and its physics steps; returns the clearance filter's report of
        the tick."""
        sim = self.sim
        m, d, ix = sim.model, sim.data, sim.index
        d.ctrl[ix.arm_actuators] = sim.controller.tick(d.qpos[ix.arm_qpos])
        mujoco.mj_step(m, d, nstep=sim.params.substeps)
        return sim.controller.clearance_report

    def joints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d, ix = self.sim.data, self.sim.index
        return (d.qpos[ix.arm_qpos].copy(), d.qvel[ix.arm_qvel].copy(),
                d.qfrc_actuator[ix.arm_qvel].copy())


PARAMETERS = (
    Param('control_rate', 100.0, 'rate (Hz) of the controller ticks and of /joint_states'),
    Param('seed', 0, 'seed of the scene (PouringSim.reset)'),
    Param('fixed_mug', True, 'mug at the centre of its range (the bridge default object_poses)'),
    Param('controller', '/cartesian_motion_controller',
          'Cartesian controller name; targets come on <controller>/target_frame'),
    Param('target_topic', '', 'explicit target topic; empty: <controller>/target_frame'),
    Param('joint_states_topic', '/joint_states', 'JointState topic published'),
    Param('clearance_filter', True, "keep the sim controller's clearance filter"),
)


class SimDriver(Node):
    def __init__(self, argv=None):
        super().__init__('sim_driver')
        values = declare_strict(self, PARAMETERS, argv)
        rate, seed = values['control_rate'], values['seed']
        if not rate > 0:
            raise ValueError(f'control_rate must be > 0, got {rate}')
        topic = values['target_topic'] or values['controller'].rstrip('/') + '/target_frame'
        if not topic.startswith('/'):
            topic = '/' + topic
        joint_topic = values['joint_states_topic']
        fixed, clearance = values['fixed_mug'], values['clearance_filter']
        self.double = DriverDouble(driver_sim_params(fixed, rate, clearance), seed)
        self.target_msg = None
        self.refused = 0
        self.ticks = 0
        self.clearance_ticks = 0
        self.pub = self.create_publisher(JointState, joint_topic, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, topic, self._on_target, QOS)
        self.create_service(Trigger, '~/reset_scene', self._on_reset_scene)
        self.create_timer(1.0 / rate, self._on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        start, mug = self.double.start_pose, self.double.mug_tip
        self.get_logger().info(
            f'driver double (seed {seed}) following {topic}, publishing {joint_topic} at '
            f'{rate:g} Hz; tool starts at {start.translation.round(4).tolist()}, mug_tip at '
            f'{mug.translation.round(4).tolist()}')

    def _on_target(self, msg: PoseStamped):
        self.target_msg = msg

    def _on_reset_scene(self, request, response):
        self.double.reset_scene()
        self.target_msg = None
        response.success = True
        response.message = 'scene back at its start: balls in the thermos, arm at its start pose'
        self.get_logger().info(response.message)
        return response

    def _on_tick(self):
        msg, self.target_msg = self.target_msg, None
        if msg is not None:
            try:
                check = self.double.set_target(pose_to_se3(msg.pose))
                if not check.accepted:
                    self.refused += 1
                    self.get_logger().warning(f'target refused: {check.reason}',
                                              throttle_duration_sec=2.0)
            except ValueError as exc:
                self.refused += 1
                self.get_logger().warning(f'target refused: {exc}', throttle_duration_sec=2.0)
        report = self.double.tick()
        self.ticks += 1
        if report.active:
            self.clearance_ticks += 1
            self.get_logger().warning(report.describe(), throttle_duration_sec=2.0)
        q, dq, tau = self.double.joints()
        out = JointState()
        out.header.stamp = self.get_clock().now().to_msg()
        out.name = list(scene_mod.ARM_JOINTS)
        out.position, out.velocity, out.effort = q.tolist(), dq.tolist(), tau.tolist()
        self.pub.publish(out)


def main(argv=None):
    argv = sys.argv if argv is None else argv
    argument_parser(
        'sct_sim', 'sim_driver',
        'Driver double of a real arm: the MuJoCo pouring scene in real time, publishing '
        '/joint_states and following <controller>/target_frame (service ~/reset_scene).',
        PARAMETERS).parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    started = time.monotonic()
    try:
        node = SimDriver(argv)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_until_shutdown(executor.spin)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:  # a bad parameter: one line, nothing runs
        print(f'sim_driver: {exc}' if not isinstance(exc, ParamError) else exc, file=sys.stderr)
        return 2
    finally:
        if node is not None:
            elapsed = time.monotonic() - started
            print(f'sim_driver: {node.ticks} ticks in {elapsed:.1f} s, {node.refused} targets '
                  f'refused, clearance filter acted in {node.clearance_ticks} ticks', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
