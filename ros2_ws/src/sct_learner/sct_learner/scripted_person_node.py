"""`ros2 run sct_learner scripted_person`: a stand-in for the person at a joystick.

It watches /sct/status and answers each step with the scripted pour's next 3-D SCT command
(sct_learner.demos.ScriptedPerson: the sim's scripted pour aimed at the template's pour ring),
published as sensor_msgs/Joy through the inverse of teleop's axis mapping, so `teleop
input:=joy` turns it back into the command.  ``takeover_steps`` makes it press the takeover
button at those steps of every episode (take over at the first, hand back at the second, ...),
as a person intervening would.  ``unsteadiness`` is the spread of its inputs (ScriptedPerson;
by default that of the demonstration sets of ``experiment --demos``), seeded by the episode id
at the first status of each episode.  Between statuses it repeats its last message at ``rate`` Hz,
as joystick drivers do, so teleop's joy_timeout never reads it as released.
"""
from __future__ import annotations

import dataclasses
import sys

import numpy as np
from rclpy.node import Node
from sct_msgs.msg import SctStatus
from sensor_msgs.msg import Joy

from sct_core.param_spec import Param, ParamError
from sct_core.ros_params import declare_strict

from sct_learner.config import DEMO_UNSTEADINESS
from sct_learner.teleop import JoyMapping
from sct_learner.teleop_node import QOS

PARAMETERS = (
    Param('template', 'pouring', 'template whose pour ring the scripted pour aims at'),
    Param('joy_topic', '/joy', 'the sensor_msgs/Joy topic teleop reads'),
    Param('joy_axes', [0, 1, 2], "teleop's joy_axes (the mapping is inverted)"),
    Param('joy_scale', [1.0, 1.0, 1.0], "teleop's joy_scale"),
    Param('takeover_button', 0, "teleop's joy_takeover_button"),
    Param('takeover_steps', [], 'steps of every episode at which the button is pressed (the '
                                 'first takes over, the next hands back, ...); [] never',
          kind='int_list'),
    Param('rate', 20.0, 'Hz at which the last Joy message is repeated between statuses'),
    Param('unsteadiness', DEMO_UNSTEADINESS, "standard deviation of the noise on each input "
                                             "(a person's hand; 0: the exact script)"),
)


class ScriptedPersonNode(Node):
    def __init__(self, argv=None):
        super().__init__('scripted_person')
        v = declare_strict(self, PARAMETERS, argv)
        from sct_core.loader import load_template
        from sct_learner.demos import ScriptedPerson
        try:
            self.mapping = JoyMapping(v['joy_axes'], v['joy_scale'], 0.0, v['takeover_button'])
            self.person = dataclasses.replace(
                ScriptedPerson.for_template(load_template(v['template'])),
                unsteadiness=v['unsteadiness'])
            if not v['rate'] > 0:
                raise ValueError(f'rate must be positive, got {v["rate"]}')
        except ValueError as exc:
            raise ParamError(f'scripted_person: {exc}') from None
        self.takeover_steps = frozenset(v['takeover_steps'])
        self.n_buttons = max(1, v['takeover_button'] + 1)
        self.axes = [0.0] * (max(self.mapping.axes) + 1)
        self.pub = self.create_publisher(Joy, v['joy_topic'], QOS)
        self.create_subscription(SctStatus, '/sct/status', self._on_status, QOS)
        self.create_timer(1.0 / v['rate'], lambda: self._send(False))
        self.presses = 0
        self.episode = None

    def _on_status(self, msg: SctStatus):
        if msg.terminated or msg.truncated:
            self.axes = [0.0] * len(self.axes)
            self._send(False)
            return
        if msg.episode != self.episode:
            self.episode = msg.episode
            self.person.reset(msg.episode)
        command = self.person.command(np.asarray(msg.observation), msg.state)
        self.axes = self.mapping.axes_for(command, len(self.axes))
        press = msg.step + 1 in self.takeover_steps and self.mapping.takeover_button >= 0
        self._send(press)
        if press:
            self.presses += 1
            self.get_logger().info(f'episode {msg.episode}: pressed the takeover button '
                                   f'before step {msg.step + 1}')
            self._send(False)

    def _send(self, press: bool):
        buttons = [0] * self.n_buttons
        if press:
            buttons[self.mapping.takeover_button] = 1
        msg = Joy(axes=[float(a) for a in self.axes], buttons=buttons)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(msg)


def main(argv=None):
    from sct_learner.node_main import node_main
    return node_main(
        'scripted_person',
        'A scripted stand-in for a person at a joystick: the scripted pour as '
                    'sensor_msgs/Joy for `teleop input:=joy`, pressing the takeover button at '
                    'takeover_steps.',
        PARAMETERS, lambda args: ScriptedPersonNode(argv=args), argv)


if __name__ == '__main__':
    sys.exit(main())
