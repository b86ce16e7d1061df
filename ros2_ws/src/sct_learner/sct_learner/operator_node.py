"""`ros2 run sct_learner operator`: terminal UI for the person judging real-robot episodes.

Run it in a terminal next to the robot.  It shows the running episode, step and SCT state
(/sct/status) and the bridge's state (/diagnostics); when an episode ends it asks for the
judgment and publishes it on /sct/episode_outcome with source "operator" after a grace period
during which `u` undoes it.  Key `r` calls /robot/confirm_scene_reset once the scene is back in
place.  The learner must run with feedback:=operator.  The judgment logic and the screen are in
sct_learner.operator_ui (ROS-free).
"""
from __future__ import annotations

import os
import select
import sys
import termios
import time
import tty

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from sct_msgs.msg import EpisodeOutcome, SctStatus
from std_srvs.srv import Trigger

from sct_core.param_spec import Param, ParamError, argument_parser
from sct_core.ros_params import declare_strict
from sct_core.ros_shutdown import spin_until_shutdown

from sct_learner.operator_ui import OperatorDesk, OperatorParams

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 history=HistoryPolicy.KEEP_LAST)
CODES = {'success': EpisodeOutcome.OUTCOME_SUCCESS, 'spill': EpisodeOutcome.OUTCOME_SPILL,
         'failure': EpisodeOutcome.OUTCOME_FAILURE}
NAMES = {EpisodeOutcome.OUTCOME_NONE: 'none', EpisodeOutcome.OUTCOME_SUCCESS: 'success',
         EpisodeOutcome.OUTCOME_SPILL: 'spill', EpisodeOutcome.OUTCOME_COLLISION: 'collision',
         EpisodeOutcome.OUTCOME_TIMEOUT: 'timeout', EpisodeOutcome.OUTCOME_FAILURE: 'failure',
         EpisodeOutcome.OUTCOME_ABORTED: 'aborted'}
HIDE_CURSOR, SHOW_CURSOR = '\x1b[?25l', '\x1b[?25h'


class Keyboard:
    """Keys from stdin without Enter (cbreak mode on a terminal; Ctrl-C still interrupts)."""

    def __init__(self, fd: int):
        self.fd = fd
        self.saved = None
        self.closed = False
        if os.isatty(fd):
            self.saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)

    def read(self) -> str:
        if self.closed:
            return ''
        ready, _, _ = select.select([self.fd], [], [], 0)
        if not ready:
            return ''
        data = os.read(self.fd, 64)
        if not data:
            self.closed = True  # end of input (a pipe): keep running on the topics
        return data.decode(errors='ignore')

    def restore(self):
        if self.saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)
            self.saved = None


PARAMETERS = (
    Param('grace_period', 3.0, 'seconds a judgment can be undone (key u) before it is sent'),
    Param('remind_every', 10.0, 'seconds between reminders while an episode waits for a '
                                'judgment'),
    Param('source', 'operator', 'source field of the published EpisodeOutcome'),
    Param('diagnostics_name', 'sara_bridge: safety', 'DiagnosticStatus name of the bridge'),
    Param('confirm_service', '/robot/confirm_scene_reset',
          'Trigger service called when the scene has been put back (key r)'),
)


class OperatorNode(Node):
    def __init__(self, out=sys.stdout, argv=None):
        super().__init__('operator')
        values = declare_strict(self, PARAMETERS, argv)
        params = OperatorParams(grace_period=values['grace_period'],
                                remind_every=values['remind_every'])
        self.source = values['source']
        self.bridge_name = values['diagnostics_name']
        confirm = values['confirm_service']
        self.desk = OperatorDesk(params)
        self.out = out
        self.keyboard = Keyboard(sys.stdin.fileno())
        self.pub = self.create_publisher(EpisodeOutcome, '/sct/episode_outcome', QOS)
        self.create_subscription(SctStatus, '/sct/status', self._on_status, QOS)
        self.create_subscription(EpisodeOutcome, '/sct/episode_outcome', self._on_outcome, QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.confirm_client = self.create_client(Trigger, confirm)
        self.confirm_name = confirm
        self._screen = None
        self._bell = False
        self.create_timer(0.05, self._on_timer)
        self.out.write(HIDE_CURSOR)
        self._draw(force=True)

    def _on_status(self, msg: SctStatus):
        self.desk.on_status(msg.episode, msg.step, msg.state, msg.transition_distance,
                            msg.terminated or msg.truncated, time.monotonic())

    def _on_outcome(self, msg: EpisodeOutcome):
        self.desk.on_outcome(msg.episode, NAMES.get(msg.outcome, str(msg.outcome)), msg.source)

    def _on_diagnostics(self, msg: DiagnosticArray):
        for status in msg.status:
            if status.name == self.bridge_name:
                values = {kv.key: kv.value for kv in status.values}
                self.desk.on_robot(status.message, values.get('mode') == 'confirming')

    def _confirm_reset(self):
        if not self.confirm_client.service_is_ready():
            self.desk.on_confirm_result(False, f'{self.confirm_name} is not served (is '
                                               'sara_bridge running?)')
            return
        future = self.confirm_client.call_async(Trigger.Request())

        def done(f):
            result = f.result()
            if result is None:
                self.desk.on_confirm_result(False, 'no answer')
            else:
                self.desk.on_confirm_result(result.success, result.message)
        future.add_done_callback(done)

    def _on_timer(self):
        now = time.monotonic()
        for key in self.keyboard.read():
            if key == '\x03':
                raise KeyboardInterrupt
            if self.desk.on_key(key, now) == 'confirm_reset':
                self._confirm_reset()
        poll = self.desk.poll(now)
        if poll.publish is not None:
            j = poll.publish
            msg = EpisodeOutcome(episode=j.episode, outcome=CODES[j.outcome], source=self.source,
                                 steps=j.steps, note=f'judged by the operator: {j.outcome}')
            msg.header.stamp = self.get_clock().now().to_msg()
            self.pub.publish(msg)
        self._bell = self._bell or poll.bell
        self._draw()
        if self.desk.quit:
            raise KeyboardInterrupt

    def _draw(self, force=False):
        now = time.monotonic()
        screen = '\n'.join(self.desk.lines(now))
        if force or self._bell or screen != self._screen:
            self._screen = screen
            self.out.write(self.desk.render(now, bell=self._bell))
            self.out.flush()
            self._bell = False

    def close(self):
        self.keyboard.restore()
        self.out.write(SHOW_CURSOR + '\r\n')
        self.out.flush()


def main(argv=None):
    argv = sys.argv if argv is None else argv
    argument_parser(
        'sct_learner', 'operator',
        'Terminal UI for judging real-robot episodes: keys s success, p spill, f failure, '
        'u undo (within grace_period), r scene reset done, q quit. Publishes '
        '/sct/episode_outcome (source "operator"); run the learner with feedback:=operator.',
        PARAMETERS).parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    try:
        node = OperatorNode(argv=argv)
        spin_until_shutdown(lambda: rclpy.spin(node))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParamError as exc:  # an unknown or wrong-typed parameter: one line, nothing runs
        print(exc, file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
