"""Reading rosbag2 bags, including bags whose writer was killed or is still running.

A complete bag is read with rosbags' Reader as it is.  A bag without an MCAP footer (its
recorder died, or is still recording) is read through `recover()`: the file's complete
records (every complete chunk) are copied, the MCAP is sealed with a footer, and rosbags'
own reader rewrites the messages into a complete, indexed bag.  `open_bag()` does this in a
temporary directory and never changes the bag it reads; `recover(bag)` with no destination
repairs the bag in place.  This module never imports rclpy.
"""
from __future__ import annotations

import contextlib
import shutil
import struct
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from ruamel.yaml import YAML

from .typestore import (decoding_store, default_typestore, ensure_type,
                        register_bag_definitions)
from .writer import BAG_VERSION, STATE_KEY

MAGIC = b'\x89MCAP0\r\n'
# MCAP record opcodes that may appear in the data section.
_OP_FOOTER, _OP_DATA_END = 0x02, 0x0F
_DATA_OPS = frozenset(range(0x01, 0x10)) - {_OP_FOOTER}


class BagError(ValueError):
    """A path that is not a readable bag, named in the message."""


@dataclass(frozen=True)
class BagMessage:
    """One message of a bag: topic, type, receive time (ns) and CDR bytes."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


def _load_yaml(path: Path):
    try:
        return YAML(typ='safe').load(path.read_text())
    except Exception as exc:  # noqa: BLE001 - any parse failure names the file
        raise BagError(f'{path}: cannot be read as YAML ({exc})') from None


def bag_metadata(bag) -> dict | None:
    """The rosbag2_bagfile_information of bag/metadata.yaml, or None when there is none."""
    path = Path(bag) / 'metadata.yaml'
    if not path.is_file():
        return None
    data = _load_yaml(path) or {}
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{path}: no rosbag2_bagfile_information')
    return info


def storage_files(bag) -> list[Path]:
    """The MCAP files of a bag (from metadata.yaml, else every *.mcap in the directory)."""
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f'{bag} is not a bag directory')
    info = bag_metadata(bag)
    if info and info.get('storage_identifier', 'mcap') != 'mcap':
        raise BagError(f'{bag}: storage {info.get("storage_identifier")!r} is not mcap')
    if info and info.get('relative_file_paths'):
        files = [bag / Path(p).name for p in info['relative_file_paths']]
    else:
        files = sorted(bag.glob('*.mcap'))
    if not files or not all(f.is_file() for f in files):
        raise BagError(f'{bag}: no MCAP storage file found')
    return files


def mcap_has_footer(path: Path) -> bool:
    """True when an MCAP file ends with a footer record and the closing magic."""
    size = path.stat().st_size
    if size < 8 + 37:
        return False
    with path.open('rb') as f:
        f.seek(-37, 2)
        tail = f.read(37)
    return tail[:9] == b'\x02\x14\x00\x00\x00\x00\x00\x00\x00' and tail[-8:] == MAGIC


def is_complete(bag) -> bool:
    """True when the bag was closed by its writer (footer present, metadata final)."""
    info = bag_metadata(bag)
    if info is None:
        return False
    if ((info.get('custom_data') or {}).get(STATE_KEY)) == 'recording':
        return False
    return all(mcap_has_footer(f) for f in storage_files(bag))


def complete_records_end(path: Path) -> int:
    """Byte offset after the last complete record of an MCAP data section.

    Records are walked from the header on; the walk stops at the footer or data-end record, at
    an unknown opcode, or at a record that the file's end cuts short.
    """
    size = path.stat().st_size
    with path.open('rb') as f:
        magic = f.read(8)
        if len(magic) < 8 and MAGIC.startswith(magic):
            return 0  # the writer died before its first bytes reached the disk
        if magic != MAGIC:
            raise BagError(f'{path}: not an MCAP file (bad magic)')
        pos = 8
        end = pos
        while pos + 9 <= size:
            f.seek(pos)
            op = f.read(1)[0]
            (length,) = struct.unpack('<Q', f.read(8))
            if op not in _DATA_OPS or op == _OP_DATA_END or pos + 9 + length > size:
                break
            pos += 9 + length
            end = pos
        return end


def seal_mcap(src: Path, dst: Path) -> int:
    """Copy the complete records of `src` to `dst` and close it with data-end and footer.

    The result is a valid MCAP without a summary section; returns the bytes of `src` kept.
    """
    keep = complete_records_end(src)
    if keep <= 8:
        raise BagError(f'{src}: no complete MCAP header record')
    with src.open('rb') as fin, dst.open('wb') as fout:
        remaining = keep
        while remaining:
            block = fin.read(min(remaining, 1 << 20))
            fout.write(block)
            remaining -= len(block)
        fout.write(bytes([_OP_DATA_END]) + struct.pack('<QI', 4, 0))
        fout.write(bytes([_OP_FOOTER]) + struct.pack('<QQQI', 20, 0, 0, 0))
        fout.write(MAGIC)
    return keep


def _copy_into(writer: Writer, reader: Reader, info: dict | None, store) -> dict[str, int]:
    """Add the reader's connections to writer and copy every message; returns counts."""
    hashes = {}
    for entry in (info or {}).get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata', {})
        hashes[(meta.get('name'), meta.get('type'))] = meta.get('type_description_hash')
    conns = {}
    for conn in reader.connections:
        digest = hashes.get((conn.topic, conn.msgtype)) or conn.digest
        if not digest:
            register_bag_definitions(store, conn.msgtype, conn.msgdef.data)
            digest = store.hash_rihs01(conn.msgtype)
        conns[conn.id] = writer.add_connection(
            conn.topic, conn.msgtype, msgdef=conn.msgdef.data, rihs01=digest,
            serialization_format=conn.ext.serialization_format,
            offered_qos_profiles=conn.ext.offered_qos_profiles)
    counts: dict[str, int] = {}
    for conn, stamp, data in reader.messages():
        writer.write(conns[conn.id], stamp, data)
        counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return counts


def _add_listed_topics(writer: Writer, info: dict | None, store) -> None:
    """Topics metadata.yaml lists but no complete chunk holds: added without messages."""
    have = {(c.topic, c.msgtype) for c in writer.connections}
    for entry in (info or {}).get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata', {})
        key = (meta.get('name'), meta.get('type'))
        if None in key or key in have:
            continue
        try:
            msgtype = ensure_type(store, key[1])
        except ValueError:
            continue  # a type this machine does not know; it had no messages anyway
        writer.add_connection(key[0], msgtype, typestore=store,
                              serialization_format=meta.get('serialization_format', 'cdr'),
                              offered_qos_profiles=parse_qos(
                                  meta.get('offered_qos_profiles') or []))
        have.add(key)


def recover(bag, out=None) -> Path:
    """Rewrite a cut-short bag into a complete one holding every message of its complete chunks.

    With `out`, the recovered bag is written there (it must not exist) and `bag` is left as it
    is; without, `bag` is replaced in place.  A bag that is already complete is copied to `out`
    (or left alone).  Returns the path of the complete bag.
    """
    bag = Path(bag)
    files = storage_files(bag)
    info = bag_metadata(bag)
    if is_complete(bag):
        if out is not None:
            shutil.copytree(bag, out)
            return Path(out)
        return bag
    # In place, the new bag is built beside the old one under the same name (rosbags names
    # the storage file after its directory), then swapped in.
    scratch = bag.with_name(f'.{bag.name}.recovering') if out is None else None
    target = Path(out) if out is not None else scratch / bag.name
    if (scratch or target).exists():
        raise BagError(f'{scratch or target} exists already (an interrupted recovery?)')
    if scratch is not None:
        scratch.mkdir()
    custom = dict((info or {}).get('custom_data') or {})
    custom[STATE_KEY] = 'recovered'
    store = default_typestore()
    with tempfile.TemporaryDirectory(prefix='sct_bag_seal_') as tmp:
        writer = Writer(target, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        try:
            for index, src in enumerate(files):
                if complete_records_end(src) <= 8:
                    continue  # not even the MCAP header was written
                sealed = Path(tmp) / f'part{index}.mcap'
                seal_mcap(src, sealed)
                with Reader(sealed) as reader:
                    _copy_into(writer, reader, info, store)
            _add_listed_topics(writer, info, store)
            for key, value in custom.items():
                writer.set_custom_data(str(key), str(value))
        except BaseException:
            writer.abort()
            shutil.rmtree(scratch or target, ignore_errors=True)
            raise
        writer.close()
    if scratch is not None:
        old = bag.with_name(f'.{bag.name}.partial')
        bag.rename(old)
        target.rename(bag)
        shutil.rmtree(old)
        scratch.rmdir()
        return bag
    return target


@contextlib.contextmanager
def open_bag(bag) -> Iterator[Reader]:
    """An open rosbags Reader on `bag`; a cut-short or live bag is read through `recover()`."""
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f'bag {bag} does not exist')
    if is_complete(bag):
        with Reader(bag) as reader:
            yield reader
        return
    with tempfile.TemporaryDirectory(prefix='sct_bag_') as tmp:
        try:
            path = recover(bag, Path(tmp) / bag.name)
        except ReaderError as exc:
            raise BagError(f'{bag}: {exc}') from None
        with Reader(path) as reader:
            yield reader


def iter_messages(bag, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """Every message of `bag` (optionally only `topics`) in time order, undecoded."""
    wanted = set(topics) if topics is not None else None
    with open_bag(bag) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        for conn, stamp, data in reader.messages(connections=conns):
            yield BagMessage(conn.topic, conn.msgtype, stamp, bytes(data))


def iter_decoded(bag, topics: Iterable[str] | None = None, typestore=None):
    """(topic, stamp_ns, message) for every message of `bag`, decoded with rosbags."""
    store = typestore if typestore is not None else default_typestore()
    with open_bag(bag) as reader:
        wanted = set(topics) if topics is not None else None
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        stores = {c.id: decoding_store(store, c.msgtype, c.msgdef.data) for c in conns}
        if not conns:
            return
        for conn, stamp, data in reader.messages(connections=conns):
            yield conn.topic, stamp, stores[conn.id].deserialize_cdr(data, conn.msgtype)


def topic_counts(bag) -> dict[str, int]:
    """Messages per topic, counted by reading the bag."""
    counts: dict[str, int] = {}
    for msg in iter_messages(bag):
        counts[msg.topic] = counts.get(msg.topic, 0) + 1
    return counts
