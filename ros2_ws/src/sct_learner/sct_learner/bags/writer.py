"""Crash-tolerant rosbag2 (MCAP) writing on top of rosbags' Writer.

rosbags writes metadata.yaml and the MCAP summary only when a bag is closed, and it keeps
messages in memory until a chunk reaches 1 MiB.  A recorder that is killed would leave a file
with no readable data.  `BagWriter` therefore

* writes metadata.yaml as soon as the bag is opened and rewrites it (atomically) whenever a
  topic is added and at each `flush(metadata=True)`, marked ``custom_data['rlsct.state'] =
  'recording'`` until the bag is closed;
* closes the pending MCAP chunk and hands it to the operating system at every `flush()` and
  whenever the pending chunk grows past `chunk_bytes`, so a killed writer loses at most the
  messages of the chunk in progress.

A bag left by a killed writer has every complete chunk but no MCAP footer;
`sct_learner.bags.reader` opens such bags and `recover()` rewrites them into complete ones.
This module never imports rclpy.
"""
from __future__ import annotations

import dataclasses
import os
from io import StringIO
from pathlib import Path

from rosbags.interfaces import (Connection, ConnectionExtRosbag2, Qos, QosDurability,
                                QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter
from ruamel.yaml import YAML

from .typestore import default_typestore, ensure_type

#: custom_data key that says whether a bag was closed ('complete'), is being written
#: ('recording') or was rebuilt from a cut-short file ('recovered').
STATE_KEY = 'rlsct.state'
BAG_VERSION = 9

if not hasattr(McapWriter, 'close_chunk'):  # pragma: no cover - guards a rosbags upgrade
    raise ImportError('rosbags McapWriter has no close_chunk(); sct_learner.bags needs '
                      'rosbags 0.11 (see requirements.txt)')


def reliable_qos(depth: int = 1000) -> Qos:
    """The offered QoS stored for recorded topics: reliable, keep-last `depth`, volatile."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


@dataclasses.dataclass
class WriterParams:
    """How often a bag being written is made durable."""

    chunk_bytes: int = 256 * 1024
    """Close the pending MCAP chunk once it holds this many bytes (rosbags' own limit is 1 MiB)."""
    fsync: bool = False
    """Also fsync the file at every flush (survives power loss, not only a killed process)."""

    def __post_init__(self):
        if not (isinstance(self.chunk_bytes, int) and self.chunk_bytes > 0):
            raise ValueError(f'chunk_bytes must be a positive integer, got {self.chunk_bytes!r}')


class BagWriter:
    """A rosbag2 bag (MCAP storage, format version 9) that stays readable if its writer dies.

    >>> with BagWriter('bags/run1') as bag:
    ...     bag.add_topic('/sct/status', 'sct_msgs/msg/SctStatus')
    ...     bag.write('/sct/status', stamp_ns, cdr_bytes)

    Timestamps are kept non-decreasing (a timestamp older than the last one written is raised
    to it), which keeps bags readable by sequential scanning.
    """

    def __init__(self, path, params: WriterParams | None = None, typestore=None,
                 custom_data: dict[str, str] | None = None):
        self.path = Path(path)
        self.params = params or WriterParams()
        self.typestore = typestore if typestore is not None else default_typestore()
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._custom = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._connections: dict[str, Connection] = {}
        self._last_ns = 0
        self._open = False
        self._metadata_stale = False
        self.flushes = 0

    # -- life cycle -------------------------------------------------------------------------
    def open(self) -> 'BagWriter':
        """Create the bag directory (it must not exist) and write the first metadata.yaml."""
        self._writer.open()
        self._open = True
        for key, value in self._custom.items():
            self._writer.set_custom_data(key, value)
        self._writer.set_custom_data(STATE_KEY, 'recording')
        self._writer.storage.bio.flush()  # the MCAP header is on disk from the start
        self.write_metadata()
        return self

    def close(self) -> None:
        """Write the MCAP summary and the final metadata.yaml."""
        if not self._open:
            return
        self._open = False
        self._writer.set_custom_data(STATE_KEY, 'complete')
        self._writer.close()

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a string in the bag's metadata custom_data (written at the next flush)."""
        if key == STATE_KEY:
            raise ValueError(f'custom_data key {key!r} is kept by BagWriter itself')
        self._writer.set_custom_data(str(key), str(value))
        self._metadata_stale = True

    # -- topics and messages -----------------------------------------------------------------
    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of the topics added so far."""
        return {topic: conn.msgtype for topic, conn in self._connections.items()}

    @property
    def message_count(self) -> int:
        return sum(self._writer.counts.values())

    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {topic: self._writer.counts[conn.id] for topic, conn in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, qos: Qos | None = None) -> None:
        """Register a topic; its type's definition comes from the typestore."""
        self._check_open()
        if topic in self._connections:
            if self._connections[topic].msgtype != msgtype:
                raise ValueError(f'topic {topic!r} already recorded as '
                                 f'{self._connections[topic].msgtype}, not {msgtype}')
            return
        msgtype = ensure_type(self.typestore, msgtype)
        conn = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, serialization_format='cdr',
            offered_qos_profiles=[qos or reliable_qos()])
        self._connections[topic] = conn
        self.write_metadata()

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one CDR-serialized message received at `stamp_ns` (ns since the epoch)."""
        conn = self._connections.get(topic)
        if conn is None:
            raise ValueError(f'topic {topic!r} was not added to bag {self.path}')
        stamp_ns = max(int(stamp_ns), self._last_ns)
        self._last_ns = stamp_ns
        self._writer.write(conn, stamp_ns, data)
        storage = self._writer.storage
        if storage.chunk.bio.tell() >= self.params.chunk_bytes:
            self._close_chunk()

    def flush(self, metadata: bool = True) -> bool:
        """Make every message written so far durable; returns False when there was nothing new.

        With `metadata`, metadata.yaml is refreshed with the current counts as well.
        """
        self._check_open()
        wrote = bool(self._writer.storage.chunk.msgs)
        if wrote:
            self._close_chunk()
        if metadata and (wrote or self._metadata_stale):
            self.write_metadata()
        return wrote

    # -- internals ----------------------------------------------------------------------------
    def _check_open(self):
        if not self._open:
            raise ValueError(f'bag {self.path} is not open')

    def _close_chunk(self):
        storage = self._writer.storage
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
        if self.params.fsync:
            os.fsync(storage.bio.fileno())
        self.flushes += 1
        self._metadata_stale = True

    def metadata_dict(self) -> dict:
        """metadata.yaml contents for the messages written so far (rosbag2 format 9)."""
        w = self._writer
        name = w.storage.path.name
        count = sum(w.counts.values())
        start = w.min_timestamp if count else 0
        duration = max(0, w.max_timestamp - w.min_timestamp) if count else 0
        topics = [
            {'topic_metadata': {
                'name': c.topic, 'type': c.msgtype,
                'serialization_format': c.ext.serialization_format,
                'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                'type_description_hash': c.digest},
             'message_count': w.counts[c.id]}
            for c in w.connections if isinstance(c.ext, ConnectionExtRosbag2)]
        return {'rosbag2_bagfile_information': {
            'version': w.version, 'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': topics,
            'compression_format': '', 'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': dict(w.custom_data) or None,
            'ros_distro': 'rosbags'}}

    def write_metadata(self) -> None:
        """Atomically replace metadata.yaml with `metadata_dict()`."""
        write_metadata_file(self.path, self.metadata_dict())
        self._metadata_stale = False


def write_metadata_file(bag: Path, metadata: dict) -> None:
    """Write `metadata` to bag/metadata.yaml through a temporary file and a rename."""
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    text = StringIO()
    yaml.dump(metadata, text)
    tmp = Path(bag) / 'metadata.yaml.tmp'
    tmp.write_text(text.getvalue(), 'utf8')
    tmp.replace(Path(bag) / 'metadata.yaml')
