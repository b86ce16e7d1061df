"""`ros2 run sct_learner record`: write the graph's topics to bags/<run>/ (rosbag2, MCAP).

The node subscribes with raw=True, so each callback receives the CDR bytes as they came off
the wire and appends them to the bag without deserializing.  The five graph topics
(/sct/action, /robot/target_pose, /robot/state, /sct/status, /sct/episode_outcome) are
subscribed at start with a reliable, keep-last `depth` QoS; further topics named by the
`topics` parameter are subscribed once they appear in the graph, with a QoS compatible with
their publishers.

Durability: the bag is flushed (pending MCAP chunk closed and handed to the OS, metadata.yaml
refreshed) every `flush_period` seconds, at every /sct/episode_outcome, at every terminal
/sct/status (the last step of an episode) and whenever the pending chunk exceeds
`chunk_bytes`.  A recorder killed with SIGKILL leaves a bag that opens
(`sct_learner.bags.open_bag`, `analyze`, `replay`) with every message up to the last flush.
SIGINT / SIGTERM take the messages already delivered, then close the bag cleanly.

After the flush at an episode's terminal status the recorder publishes the episode id on
/bag/episode_saved (std_msgs/UInt32): the episode's end is then in the file.  The learner
waits for it before it stores, checkpoints and logs the episode, so a recorder killed at any
moment never leaves a logged episode whose end the bag lacks.
"""
from __future__ import annotations

import importlib
import signal
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2.errors import WriterError
from std_msgs.msg import UInt32
from sct_core.param_spec import Param, ParamError, argument_parser
from sct_core.ros_params import declare_strict
from sct_core.ros_shutdown import spin_until_shutdown

from .typestore import EPISODE_SAVED_TOPIC, GRAPH_TOPICS, normalize_msgtype
from .writer import BagWriter, WriterParams, reliable_qos

OUTCOME_TOPIC = '/sct/episode_outcome'
STATUS_TOPIC = '/sct/status'


def message_class(msgtype: str):
    """The rclpy message class of 'pkg/msg/Name' (ValueError naming an unknown type)."""
    pkg, _, name = normalize_msgtype(msgtype).split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {msgtype!r} has no Python module {pkg}.msg.{name}: '
                         'is its package built and sourced?') from None


def default_run_name() -> str:
    return datetime.now().strftime('run_%Y%m%d_%H%M%S')


PARAMETERS = (
    Param('output', '', 'bag directory to create; default <bag_dir>/<run>'),
    Param('bag_dir', 'bags', 'parent of the run bags'),
    Param('run', '', 'run name; default run_<date>_<time>'),
    Param('topics', (), 'further topics to record (subscribed once they appear)', 'str_list'),
    Param('depth', 1000, 'history depth of the subscriptions'),
    Param('flush_period', 0.5, 'seconds between flushes'),
    Param('chunk_bytes', 256 * 1024, 'MCAP chunk size bound'),
    Param('fsync', False, 'fsync at every flush'),
    Param('condition', '', 'stored in the bag custom_data'),
    Param('discovery_period', 1.0, 'seconds between looks for the extra topics'),
)


class Recorder(Node):
    """Records topics to one bag; see the module docstring for parameters and durability."""

    def __init__(self, run: str = '', output: str = '', extra_topics=(), argv=None):
        super().__init__('sct_recorder')
        values = declare_strict(self, PARAMETERS, argv)
        # -p / a params file override the command-line options.
        values['output'] = values['output'] or output
        values['run'] = values['run'] or run
        values['topics'] = values['topics'] or tuple(extra_topics)
        get = values.__getitem__
        out = get('output') or str(Path(get('bag_dir')) / (get('run') or default_run_name()))
        self.depth = int(get('depth'))
        if self.depth < 1:
            raise ValueError(f'depth must be >= 1, got {self.depth}')
        flush_period = float(get('flush_period'))
        if not flush_period > 0:
            raise ValueError(f'flush_period must be > 0, got {flush_period}')
        custom = {'rlsct.recorder': 'sct_learner record', 'rlsct.run': Path(out).name}
        if get('condition'):
            custom['rlsct.condition'] = get('condition')
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        self.bag = BagWriter(out, WriterParams(chunk_bytes=int(get('chunk_bytes')),
                                               fsync=bool(get('fsync'))), custom_data=custom)
        self.bag.open()
        self.received = 0
        self.last_receive = time.monotonic()
        self._subs = {}
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.saved_pub = self.create_publisher(UInt32, EPISODE_SAVED_TOPIC, qos)
        for topic, msgtype in GRAPH_TOPICS.items():
            self._subscribe(topic, msgtype, qos)
        extra = list(get('topics'))
        self.wanted = [t for t in dict.fromkeys(extra) if t and t not in self._subs]
        if self.wanted:
            self.create_timer(float(get('discovery_period')), self._discover)
        self.create_timer(flush_period, self._flush)
        self.get_logger().info(f'recording {len(self._subs)} topics to {out}'
                               + (f', waiting for {self.wanted}' if self.wanted else ''))

    def _subscribe(self, topic, msgtype, qos):
        cls = message_class(msgtype)
        offered = reliable_qos(qos.depth)
        if qos.reliability == ReliabilityPolicy.BEST_EFFORT:
            offered = offered._replace(reliability=QosReliability.BEST_EFFORT)
        if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            offered = offered._replace(durability=QosDurability.TRANSIENT_LOCAL)
        self.bag.add_topic(topic, msgtype, offered)
        write = self.bag.write
        clock = self.get_clock()
        flush_now = topic == OUTCOME_TOPIC
        status_cls = cls if topic == STATUS_TOPIC else None

        def on_message(data, topic=topic):
            write(topic, clock.now().nanoseconds, data)
            self.received += 1
            self.last_receive = time.monotonic()
            if flush_now:
                self.bag.flush(metadata=False)
            elif status_cls is not None:
                status = deserialize_message(data, status_cls)
                if status.terminated or status.truncated:
                    self.bag.flush(metadata=False)
                    self.saved_pub.publish(UInt32(data=status.episode))

        # Only the 'matched' event: with rclpy's EventsExecutor (Jazzy) a 'message_lost'
        # handler can deadlock in take_data under load.
        events = SubscriptionEventCallbacks(
            matched=lambda info, topic=topic: self._on_matched(topic, info))
        self._subs[topic] = self.create_subscription(cls, topic, on_message, qos, raw=True,
                                                     event_callbacks=events)

    def _on_matched(self, topic, info):
        self.get_logger().info(f'{topic}: {info.current_count} publisher(s) matched')

    def _discover(self):
        names = dict(self.get_topic_names_and_types())
        for topic in list(self.wanted):
            types = names.get(topic)
            if not types:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            best_effort = infos and all(
                i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos)
            latched = infos and all(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                             else ReliabilityPolicy.RELIABLE),
                durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                            else DurabilityPolicy.VOLATILE))
            try:
                self._subscribe(topic, types[0], qos)
            except ValueError as exc:
                self.get_logger().error(f'cannot record {topic}: {exc}')
            else:
                self.get_logger().info(f'recording {topic} ({types[0]})')
            self.wanted.remove(topic)

    def _flush(self):
        self.bag.flush(metadata=True)

    def drain(self, executor, quiet=0.3, limit=5.0):
        """Take messages already delivered until none arrived for `quiet` s (at most `limit`)."""
        end = time.monotonic() + limit
        self.last_receive = time.monotonic()
        while time.monotonic() < end and time.monotonic() - self.last_receive < quiet:
            executor.spin_once(timeout_sec=0.05)

    def close_bag(self):
        self.bag.close()
        counts = ', '.join(f'{t}: {n}' for t, n in self.bag.counts().items())
        self.get_logger().info(f'closed {self.bag.path} ({counts})')


def make_executor(kind: str):
    """The executor the recorder spins: 'events' (C++ events executor) or 'single'."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ValueError(f"executor must be 'events' or 'single', got {kind!r}")


def parse_args(argv):
    parser = argument_parser('sct_learner', 'record',
                             'Record the RL-SCT graph topics to a rosbag2 (MCAP) bag.',
                             PARAMETERS)
    parser.add_argument('-o', '--output', default='', help='bag directory to create')
    parser.add_argument('--run', default='', help='run name (bag bags/<run>)')
    parser.add_argument('--topics', nargs='*', default=[], help='further topics to record')
    parser.add_argument('--executor', choices=('events', 'single'), default='events',
                        help="rclpy executor: 'events' (rclpy's C++ EventsExecutor, several "
                             "times the throughput) or 'single' (SingleThreadedExecutor)")
    return parser.parse_args(remove_ros_args(argv)[1:])


def main(args=None):
    argv = sys.argv if args is None else args
    options = parse_args(argv)
    stop = threading.Event()
    # Signals only set a flag: the loop below finishes the message in hand, takes what has
    # been delivered and closes the bag, so a chunk is never cut in the middle of a write.
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    try:
        try:
            node = Recorder(options.run, options.output, options.topics, argv)
        except ParamError as exc:
            print(exc, file=sys.stderr)
            sys.exit(2)
        except (ValueError, WriterError) as exc:
            print(f'record: {exc}', file=sys.stderr)
            sys.exit(1)
        executor = make_executor(options.executor)
        executor.add_node(node)
        def spin():
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        spin_until_shutdown(spin)
        node.drain(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close_bag()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
