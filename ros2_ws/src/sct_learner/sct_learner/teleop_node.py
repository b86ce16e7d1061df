"""`ros2 run sct_learner teleop`: a person's 3-D command for the SCT, from a keyboard or a Joy topic.

The command is published at the step rate on /sct/teleop/action as an SctAction marked
``source = SOURCE_PERSON`` (episode and step: the step after the latest /sct/status), and
whether the person has taken over from the policy on /sct/teleop/engaged (std_msgs/Bool,
latched).  The learner (``train --interventions`` or a demonstration recording) sends it to the
engine on /sct/action, so it goes through the same template, constraints and safety filter as
the policy's actions.

input:=keyboard (default) reads keys from this terminal and draws the state;
input:=joy maps a sensor_msgs/Joy topic (a joystick or SpaceMouse driver, or the scripted
stand-in `scripted_person`).  Keys and the axis mapping: sct_learner.teleop (ROS-free).
"""
from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sct_msgs.msg import SctAction, SctStatus
from sensor_msgs.msg import Joy
from std_msgs.msg import Bool

from sct_core.param_spec import Param, ParamError
from sct_core.ros_params import declare_strict

from sct_learner.teleop import JoyMapping, JoyTeleop, KeyTeleop, keys_help

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ACTION_TOPIC = '/sct/teleop/action'
ENGAGED_TOPIC = '/sct/teleop/engaged'
INPUTS = ('keyboard', 'joy')

PARAMETERS = (
    Param('input', 'keyboard', "where the command comes from: 'keyboard' (this terminal) or "
                               "'joy' (a sensor_msgs/Joy topic)"),
    Param('inputs', 3, 'inputs of the template (3 for pouring, 6 for none)'),
    Param('rate', 10.0, 'Hz at which the command is published (the step rate)'),
    Param('engaged', False, 'start with the person driving (a demonstration recording drives '
                            'every step anyway)'),
    Param('speed', 0.5, 'keyboard: command of a held key, 0.1-1.0 (keys 1-9, 0, +, -)'),
    Param('key_hold', 0.7, 'keyboard: seconds an input stays on after its key\'s last press or '
                           'repeat (longer than the terminal\'s first repeat delay)'),
    Param('joy_topic', '/joy', 'joy: the sensor_msgs/Joy topic'),
    Param('joy_axes', [0, 1, 2], 'joy: Joy axis index of each input'),
    Param('joy_scale', [1.0, 1.0, 1.0], 'joy: factor of each input (-1 flips a direction)'),
    Param('joy_deadzone', 0.05, 'joy: |axis| below this reads 0'),
    Param('joy_takeover_button', 0, 'joy: button that takes over / hands back (-1: none)'),
    Param('joy_timeout', 0.5, 'joy: seconds after which the last Joy message counts as '
                              'released (command 0)'),
)


class TeleopNode(Node):
    def __init__(self, argv=None, out=sys.stdout):
        super().__init__('teleop')
        v = declare_strict(self, PARAMETERS, argv)
        if v['input'] not in INPUTS:
            raise ParamError(f'teleop: parameter input: expected one of {", ".join(INPUTS)}, '
                             f'got {v["input"]!r}')
        if not v['rate'] > 0:
            raise ParamError(f'teleop: parameter rate must be positive, got {v["rate"]}')
        self.input = v['input']
        self.out = out
        try:
            if self.input == 'keyboard':
                self.device = KeyTeleop(v['inputs'], v['speed'], v['key_hold'], v['engaged'])
            else:
                mapping = JoyMapping(v['joy_axes'], v['joy_scale'], v['joy_deadzone'],
                                     v['joy_takeover_button'], v['joy_timeout'])
                if mapping.n_inputs != v['inputs']:
                    raise ValueError(f'joy_axes {list(mapping.axes)} maps {mapping.n_inputs} '
                                     f'inputs; inputs is {v["inputs"]}')
                self.device = JoyTeleop(mapping, v['engaged'])
        except ValueError as exc:
            raise ParamError(f'teleop: {exc}') from None
        self.n = v['inputs']
        self.episode, self.step, self.state = 0, 0, ''
        self.said = ''
        self.pub = self.create_publisher(SctAction, ACTION_TOPIC, QOS)
        self.engaged_pub = self.create_publisher(Bool, ENGAGED_TOPIC, LATCHED)
        self.create_subscription(SctStatus, '/sct/status', self._on_status, QOS)
        self.keyboard = None
        self._screen = None
        if self.input == 'keyboard':
            from sct_learner.operator_node import HIDE_CURSOR, Keyboard
            self.keyboard = Keyboard(sys.stdin.fileno())
            self.out.write(HIDE_CURSOR)
            self.create_timer(0.02, self._read_keys)
        else:
            self.create_subscription(Joy, v['joy_topic'], self._on_joy, QOS)
        self._engaged = None
        self._publish_engaged()
        self.create_timer(1.0 / v['rate'], self._publish)
        self.get_logger().info(f'teleop from {self.input} ({self.n} inputs) at {v["rate"]} Hz '
                               f'on {ACTION_TOPIC}; the person '
                               f'{"drives" if self.device.engaged else "does not drive"}')

    def _on_status(self, msg: SctStatus):
        ended = msg.terminated or msg.truncated
        self.episode, self.step, self.state = msg.episode, msg.step + 1, msg.state
        if ended:
            self.state = f'{msg.state} (episode ended)'

    def _on_joy(self, msg: Joy):
        try:
            said = self.device.on_joy(msg.axes, msg.buttons, time.monotonic())
        except ValueError as exc:
            self.get_logger().warning(f'Joy message refused: {exc}', throttle_duration_sec=5.0)
            return
        if said:
            self.get_logger().info(said)
        self._publish()  # a new command reaches the learner at once, not at the next tick

    def _read_keys(self):
        now = time.monotonic()
        for key in self.keyboard.read():
            if key == '\x03':
                raise KeyboardInterrupt
            self.said = self.device.on_key(key, now)
        if self.device.quit:
            raise KeyboardInterrupt
        self._publish_engaged()
        self._draw(now)

    def _publish_engaged(self):
        if self.device.engaged != self._engaged:
            self._engaged = self.device.engaged
            self.engaged_pub.publish(Bool(data=self._engaged))

    def _publish(self):
        self._publish_engaged()
        command = self.device.command(time.monotonic())
        msg = SctAction(episode=self.episode, step=self.step,
                        action=[float(c) for c in command], source=SctAction.SOURCE_PERSON)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(msg)

    def _draw(self, now):
        command = self.device.command(now)
        who = 'YOU DRIVE' if self.device.engaged else 'the policy drives (t: take over)'
        lines = [f'teleop  {who}',
                 f'command {" ".join(f"{c:+.1f}" for c in command)}   speed '
                 f'{self.device.speed:.1f}',
                 f'episode {self.episode}  step {self.step}  state {self.state or "-"}',
                 f'last key: {self.said or "-"}', keys_help(self.n)]
        screen = '\r\n'.join(lines)
        if screen != self._screen:
            self._screen = screen
            self.out.write('\x1b[H\x1b[2J' + screen + '\r\n')
            self.out.flush()

    def close(self):
        if self.keyboard is not None:
            self.keyboard.close(self.out)


def main(argv=None):
    from sct_learner.node_main import node_main
    return node_main(
        'teleop',
        'A person drives the SCT: the 3-D command from this terminal\'s keys (input:=keyboard) '
        'or a sensor_msgs/Joy topic (input:=joy), published on /sct/teleop/action at the step '
        'rate, marked as the person\'s; t (or the Joy takeover button) takes over from the '
        'policy and hands back (/sct/teleop/engaged).',
        PARAMETERS, lambda args: TeleopNode(argv=args), argv)


if __name__ == '__main__':
    sys.exit(main())
