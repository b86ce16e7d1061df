"""`ros2 run sct_learner replay bags/<run>`: republish a recorded run onto its topics.

Each message goes out as the CDR bytes that were recorded (a publisher of the recorded type
publishing serialized data), at its recorded time scaled by --rate, from --start-offset
seconds into the bag, optionally only for --topics.  Publishers use the QoS the bag stores
for the topic (reliable, keep-last 1000 for the graph topics).  A bag cut short by a crash
replays up to its last complete chunk.  ROS remapping (--ros-args -r /sct/status:=/old/status)
moves topics.  A topic recorded with another definition of its type than the installed one
(an sct_msgs of another version) is converted to the installed one, with a warning naming the
fields that change.

Replay also publishes /clock: before each message, its recorded time, so viewers and nodes with
use_sim_time follow the bag's time (a bag that recorded /clock itself replays that instead;
--no-clock turns it off).
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from rosbags.interfaces import QosDurability, QosHistory, QosReliability

from .reader import BagError, BagMessage, open_bag
from .record_node import message_class
from .replay import ReplayParams, replay_schedule
from .typestore import bag_converter, default_typestore


def qos_from_bag(profiles) -> QoSProfile:
    """An rclpy QoS from a bag's offered profiles (reliable, depth 1000 when unknown)."""
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if profiles:
        p = profiles[0]
        if p.history == QosHistory.KEEP_LAST and p.depth > 0:
            qos.depth = p.depth
        if p.reliability == QosReliability.BEST_EFFORT:
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if p.durability == QosDurability.TRANSIENT_LOCAL:
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class Replayer(Node):
    """Publishers for a bag's topics and the paced publishing loop."""

    def __init__(self, connections, topics=None, clock: bool = True):
        super().__init__('sct_replay')
        self.publishers_by_topic = {}
        for conn in connections:
            if topics is not None and conn.topic not in topics:
                continue
            if conn.topic in self.publishers_by_topic:
                continue
            self.publishers_by_topic[conn.topic] = self.create_publisher(
                message_class(conn.msgtype), conn.topic,
                qos_from_bag(conn.ext.offered_qos_profiles))
        self.published = 0
        # Not among publishers_by_topic: --wait-subscribers waits for the bag's topics only.
        self.clock_pub = None
        if clock and '/clock' not in self.publishers_by_topic:
            self.clock_pub = self.create_publisher(Clock, '/clock', QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def wait_for_subscribers(self, count: int, timeout: float) -> bool:
        """Wait until every publisher has `count` subscriptions matched (False on timeout)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() >= count
                   for p in self.publishers_by_topic.values()):
                return True
            time.sleep(0.02)
        return False

    def play(self, schedule) -> None:
        """Publish each (due seconds, message) of `schedule` at its due time."""
        start = time.monotonic()
        for due, msg in schedule:
            # Sleep in slices so Ctrl-C (which shuts the context down) ends a long gap at once.
            while (wait := start + due - time.monotonic()) > 0 and rclpy.ok():
                time.sleep(min(wait, 0.1))
            if not rclpy.ok():
                return
            if self.clock_pub is not None:
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(msg.stamp_ns, 1_000_000_000)
                self.clock_pub.publish(clock)
            self.publishers_by_topic[msg.topic].publish(msg.data)
            self.published += 1

    def wait_acked(self, timeout: float = 5.0) -> None:
        """Give reliable subscribers time to receive the last messages before exiting."""
        from rclpy.duration import Duration
        for pub in self.publishers_by_topic.values():
            pub.wait_for_all_acked(Duration(seconds=timeout))


def recorded_converters(connections, logger) -> dict:
    """Connection id -> CDR converter for the topics recorded with another definition of their
    type than the installed one (an sct_msgs of another version): replay publishes the
    installed type, so their messages are converted, and the fields that change are named."""
    store = default_typestore()
    converters = {}
    for conn in connections:
        found = bag_converter(store, conn.msgtype, conn.msgdef.data)
        if found is None:
            continue
        converters[conn.id], filled, dropped = found
        logger.warning(
            f'{conn.topic} was recorded with another definition of {conn.msgtype}: its messages '
            f'are converted to the installed one'
            + (f'; not in the recording, sent as zero/empty: {", ".join(filled)}' if filled else '')
            + (f'; not in the installed type, left out: {", ".join(dropped)}' if dropped else ''))
    return converters


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='ros2 run sct_learner replay',
        description='Republish a recorded rosbag2 run onto its topics with its timing.')
    parser.add_argument('bag', help='bag directory, e.g. bags/<run>')
    parser.add_argument('-r', '--rate', type=float, default=1.0,
                        help='playback speed factor (default 1.0)')
    parser.add_argument('--topics', nargs='+', default=None, help='only these topics')
    parser.add_argument('--start-offset', type=float, default=0.0,
                        help='start this many seconds into the bag')
    parser.add_argument('--loop', action='store_true', help='replay until interrupted')
    parser.add_argument('--delay', type=float, default=0.0,
                        help='seconds to wait after creating the publishers (discovery)')
    parser.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                        help='before publishing, wait until each topic has N subscribers')
    parser.add_argument('--no-clock', action='store_true',
                        help='do not publish /clock (the recorded time of each message)')
    parser.add_argument('--wait-timeout', type=float, default=30.0,
                        help='give up waiting for subscribers after this many seconds')
    return parser.parse_args(remove_ros_args(argv)[1:])


def main(args=None):
    argv = sys.argv if args is None else args
    options = parse_args(argv)
    try:
        params = ReplayParams(rate=options.rate, topics=options.topics,
                              start_offset=options.start_offset)
    except ValueError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        sys.exit(2)
    rclpy.init(args=argv)
    node = None
    try:
        with open_bag(options.bag) as reader:
            node = Replayer(reader.connections, params.topics, clock=not options.no_clock)
            if not node.publishers_by_topic:
                node.get_logger().error(f'no topic of {options.bag} to replay')
                sys.exit(1)
            if options.wait_subscribers > 0 and not node.wait_for_subscribers(
                    options.wait_subscribers, options.wait_timeout):
                node.get_logger().warning('not every topic has its subscribers; replaying')
            time.sleep(max(0.0, options.delay))
            conns = [c for c in reader.connections if c.topic in node.publishers_by_topic]
            converters = recorded_converters(conns, node.get_logger())
            node.get_logger().info(
                f'replaying {options.bag} ({", ".join(node.publishers_by_topic)}) '
                f'at rate {params.rate}')
            while True:
                messages = (BagMessage(c.topic, c.msgtype, stamp,
                                       converters[c.id](bytes(data)) if c.id in converters
                                       else bytes(data))
                            for c, stamp, data in reader.messages(connections=conns))
                node.play(replay_schedule(messages, reader.start_time, params))
                if not options.loop or not rclpy.ok():
                    break
            if rclpy.ok():
                node.wait_acked()
                node.get_logger().info(f'replayed {node.published} messages')
            else:
                print(f'replay: interrupted after {node.published} messages')
    except BagError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        sys.exit(1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
