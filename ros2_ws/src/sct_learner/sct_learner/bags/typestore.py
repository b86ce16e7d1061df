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

import numpy as np
from rosbags.interfaces import Nodetype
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


def decoding_store(store: Typestore, msgtype: str, msgdef: str) -> Typestore:
    """The typestore to decode a bag's `msgtype` messages with.

    `store` where the bag stores no definition or the same one (by its RIHS01 hash, which
    ignores comments), with the type registered there if it was unknown.  Where the bag was
    recorded with another definition of the type (an sct_msgs of an older or newer version),
    a store of the bag's own definitions, so its messages decode as they were written; a
    field that definition lacks is then absent from the decoded message.
    """
    msgtype = normalize_msgtype(msgtype)
    if not msgdef:
        return store
    if msgtype not in store.types:
        register_bag_definitions(store, msgtype, msgdef)
        return store
    own, digest = _bag_definition_store(msgtype, msgdef)
    return store if digest == store.hash_rihs01(msgtype) else own


@functools.lru_cache(maxsize=64)
def _bag_definition_store(msgtype: str, msgdef: str) -> tuple[Typestore, str]:
    """(Jazzy typestore with the types of a bag's stored definition, that type's RIHS01)."""
    own = get_typestore(Stores.ROS2_JAZZY)
    types = get_types_from_msg(msgdef, msgtype)
    own.register({name: td for name, td in types.items()
                  if name not in own.fielddefs or name == msgtype})
    return own, own.hash_rihs01(msgtype)


def default_message(store: Typestore, msgtype: str):
    """A message of `msgtype` with every field zero, False, '' or empty (the .msg files' own
    default values are not kept by the typestore)."""
    _, fields = store.fielddefs[msgtype]
    return store.types[msgtype](**{name: _default_value(store, desc) for name, desc in fields})


def _default_value(store: Typestore, desc):
    kind, rest = desc
    if kind == Nodetype.BASE:
        return _base_default(rest[0])
    if kind == Nodetype.NAME:
        return default_message(store, rest)
    element, count = rest
    length = count if kind == Nodetype.ARRAY else 0
    if element[0] == Nodetype.BASE and element[1][0] not in ('string', 'wstring'):
        return np.zeros(length, dtype=_NUMPY_TYPES[element[1][0]])
    return [_default_value(store, element) for _ in range(length)]


_NUMPY_TYPES = {'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8,
                'uint8': np.uint8, 'int16': np.int16, 'uint16': np.uint16,
                'int32': np.int32, 'uint32': np.uint32, 'int64': np.int64,
                'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64}


def _base_default(name: str):
    if name in ('string', 'wstring'):
        return ''
    if name == 'bool':
        return False
    return 0.0 if name.startswith('float') else 0


def convert_message(msg, store: Typestore, msgtype: str):
    """`msg` (decoded with another definition of `msgtype`) as a message of store's definition:
    fields of the same name keep their values (nested messages converted alike), fields the
    other definition lacks are zero, False, '' or empty, fields store's lacks are dropped."""
    _, fields = store.fielddefs[msgtype]
    values = {}
    for name, desc in fields:
        if not hasattr(msg, name):
            values[name] = _default_value(store, desc)
            continue
        value = getattr(msg, name)
        kind, rest = desc
        if kind == Nodetype.NAME:
            value = convert_message(value, store, rest)
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) and rest[0][0] == Nodetype.NAME:
            value = [convert_message(v, store, rest[0][1]) for v in value]
        values[name] = value
    return store.types[msgtype](**values)


def bag_converter(store: Typestore, msgtype: str, msgdef: str):
    """For a bag's connection: None where its stored definition of `msgtype` is store's (or
    it stores none); else (convert, filled, dropped): convert takes the recorded CDR bytes to
    CDR bytes of store's definition, filled and dropped name the fields the recording lacks
    (they get their defaults) and those store's definition lacks."""
    msgtype = normalize_msgtype(msgtype)
    try:
        ensure_type(store, msgtype)
    except ValueError:
        pass  # no installed definition to compare with: the bag's own is registered below
    own = decoding_store(store, msgtype, msgdef)
    if own is store:
        return None
    have = {name for name, _ in own.fielddefs[msgtype][1]}
    want = [name for name, _ in store.fielddefs[msgtype][1]]

    def convert(data: bytes) -> bytes:
        msg = convert_message(own.deserialize_cdr(data, msgtype), store, msgtype)
        return bytes(store.serialize_cdr(msg, msgtype))

    return (convert, tuple(n for n in want if n not in have),
            tuple(sorted(have - set(want))))
