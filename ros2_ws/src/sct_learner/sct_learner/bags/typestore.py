"""Message types for reading and writing bags: rosbags' ROS 2 Jazzy types plus sct_msgs.

The sct_msgs definitions are parsed from the .msg files installed in the package's share
directory (found through the ament index), so a bag always carries the definitions the graph
was built with.  Any other package's messages are loaded the same way on demand.  This module
never imports rclpy.
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

#: Topics the recorder always writes, with their message types (rosbags spelling).
GRAPH_TOPICS: dict[str, str] = {
    '/sct/action': 'sct_msgs/msg/SctAction',
    '/robot/target_pose': 'geometry_msgs/msg/PoseStamped',
    '/robot/state': 'sct_msgs/msg/RobotState',
    '/sct/status': 'sct_msgs/msg/SctStatus',
    '/sct/episode_outcome': 'sct_msgs/msg/EpisodeOutcome',
}

#: Where the recorder confirms (std_msgs/UInt32, the episode id) that an episode's terminal
#: status is in the bag file; the learner waits for it before it logs the episode.
EPISODE_SAVED_TOPIC = '/bag/episode_saved'

_TYPE_RE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(msg/)?([A-Za-z][A-Za-z0-9_]*)$')


def normalize_msgtype(msgtype: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'; ValueError naming a malformed type."""
    match = _TYPE_RE.match(msgtype)
    if not match:
        raise ValueError(f'message type {msgtype!r} is not of the form pkg/msg/Name')
    return f'{match.group(1)}/msg/{match.group(3)}'


def package_msg_dir(package: str) -> Path:
    """The installed msg/ directory of an ament package (ValueError if it has none)."""
    from ament_index_python.packages import (PackageNotFoundError,
                                             get_package_share_directory)
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise ValueError(f'package {package!r} is not in the ament index '
                         '(source tools/env.sh after make setup)') from None
    msg_dir = share / 'msg'
    if not msg_dir.is_dir():
        raise ValueError(f'package {package!r} has no msg/ directory in {share}')
    return msg_dir


def types_from_package(package: str, msg_dir: Path | None = None) -> dict:
    """rosbags type definitions parsed from every .msg file of a package."""
    msg_dir = Path(msg_dir) if msg_dir is not None else package_msg_dir(package)
    files = sorted(msg_dir.glob('*.msg'))
    if not files:
        raise ValueError(f'no .msg files in {msg_dir} for package {package!r}')
    types: dict = {}
    for path in files:
        types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    return types


def build_typestore(packages: tuple[str, ...] = ('sct_msgs',)) -> Typestore:
    """A fresh typestore: rosbags' ROS 2 Jazzy types plus the .msg types of `packages`."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for package in packages:
        store.register(types_from_package(package))
    return store


@functools.lru_cache(maxsize=1)
def default_typestore() -> Typestore:
    """The shared Jazzy + sct_msgs typestore (built once per process)."""
    return build_typestore()


def ensure_type(store: Typestore, msgtype: str) -> str:
    """Make `msgtype` known to `store`, loading its package's .msg files if needed.

    Returns the normalised type name.  Raises ValueError naming a type that neither rosbags
    nor an installed package defines.
    """
    msgtype = normalize_msgtype(msgtype)
    if msgtype in store.types:
        return msgtype
    package = msgtype.split('/')[0]
    store.register(types_from_package(package))
    if msgtype not in store.types:
        raise ValueError(f'message type {msgtype!r} is not defined by package {package!r}')
    # Field types from further packages are resolved when first used.
    return msgtype


def register_bag_definitions(store: Typestore, msgtype: str, msgdef: str) -> None:
    """Register a type from the concatenated ros2msg definition a bag stores for it."""
    if msgtype in store.types or not msgdef:
        return
    store.register(get_types_from_msg(msgdef, normalize_msgtype(msgtype)))
