"""Recording, replay and analysis of RL-SCT runs as rosbag2 bags (MCAP storage).

ROS-free library (importing this package never imports rclpy):

* `typestore`: rosbags' ROS 2 Jazzy types plus the installed sct_msgs .msg definitions.
* `writer.BagWriter`: rosbags Writer with bounded chunks and an early metadata.yaml, so a
  killed writer leaves a readable bag.
* `reader`: `open_bag`, `iter_messages`, `iter_decoded`, `recover`, `is_complete`.
* `episodes`: the per-episode table from SctStatus / EpisodeOutcome / RobotState streams.
* `plots`: Fig. 5-style learning curves across runs.
* `replay`: the timing of a replay; `synthetic`: a synthetic graph message stream.

Nodes and commands (thin): `record_node` (record), `replay_node` (replay), `analyze`.
"""
from .episodes import EpisodeRecord, compare_with_log, episode_table, episode_table_from_bag
from .reader import (BagError, BagMessage, is_complete, iter_decoded, iter_messages, open_bag,
                     recover, topic_counts)
from .typestore import GRAPH_TOPICS, build_typestore, default_typestore
from .writer import BagWriter, WriterParams

__all__ = [
    'GRAPH_TOPICS', 'BagError', 'BagMessage', 'BagWriter', 'EpisodeRecord', 'WriterParams',
    'build_typestore', 'compare_with_log', 'default_typestore', 'episode_table',
    'episode_table_from_bag', 'is_complete', 'iter_decoded', 'iter_messages', 'open_bag',
    'recover', 'topic_counts',
]
