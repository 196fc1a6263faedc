"""rosbag2 bags of hop runs with rosbags: a writer that survives a kill, repair, and reading. No rclpy.

rosbags' `Writer` keeps everything in memory until `close()` (sqlite3 commits only there; MCAP
writes a chunk per MiB and its index and footer only at close). `DurableWriter.flush()` puts what
was written so far on the disk: it commits the sqlite3 transaction, or closes the pending MCAP
chunk, and fsyncs. After a SIGKILL or a power cut the bag then has no metadata.yaml (and an MCAP
file no summary or footer); `repair()` reads every complete record and writes a new bag that
every reader accepts. It never changes the damaged bag.

The flush reaches into rosbags' storage classes (`close_chunk`, `bio`, `conn`); rosbags is pinned
in requirements.txt and tests/test_bag.py kills a writer to check that the data survives.
"""

from __future__ import annotations

import collections
import contextlib
import os
import shutil
import sqlite3
import struct
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterator

if sys.version_info >= (3, 14):
    from compression import zstd
else:  # rosbags depends on the backport
    from backports import zstd
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
BAG_VERSION = 9                      # rosbag2 metadata version of Jazzy
MCAP_MAGIC = b"\x89MCAP0\r\n"
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x03, 0x04, 0x05, 0x06


class BagError(Exception):
    """A path that is not a readable bag, or a bag that cannot be written."""


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The message types of ROS 2 Jazzy; their RIHS01 hashes equal rclpy's."""
    return get_typestore(Stores.ROS2_JAZZY)


class DurableWriter(Writer):
    """rosbags' Writer plus flush(), which makes what was written so far survive a kill."""

    def __init__(self, path: Path | str, storage: str = "mcap") -> None:
        if storage not in STORAGES:
            raise BagError(f"unknown storage {storage!r}; expected one of {sorted(STORAGES)}")
        super().__init__(Path(path), version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self.storage_name = storage

    def add_topic(self, topic: str, msgtype: str, qos: list[Qos] | None = None) -> Any:
        """A connection for a ROS 2 Jazzy message type, with its definition and type hash."""
        return self.add_connection(topic, msgtype, typestore=typestore(), offered_qos_profiles=qos or [])

    def flush(self) -> None:
        storage = self.storage
        if isinstance(storage, McapWriter):
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        elif isinstance(storage, Sqlite3Writer):
            storage.conn.commit()


class _AddTopic:
    def __init__(self, topic: str, msgtype: str, qos: list[Qos] | None) -> None:
        self.args = (topic, msgtype, qos)
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None


class BackgroundWriter:
    """A DurableWriter that lives in a thread of its own (sqlite3 wants one thread), so that
    writing and the periodic fsync (tens of ms on a loaded disk) never stall the thread that takes
    messages from DDS: `put()` only appends to a queue, in order with the connections added."""

    def __init__(self, path: Path | str, storage: str, flush_period_s: float) -> None:
        self.path = Path(path)
        self.flush_period_s = flush_period_s
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._wake = threading.Event()
        self._opened = threading.Event()
        self._stop = False
        self.error: BaseException | None = None
        self._writer = DurableWriter(path, storage)   # checks the arguments here
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()
        self._opened.wait()
        if self.error is not None:
            self._thread.join()
            raise BagError(f"cannot create the bag {path}: {self.error}")

    def add_topic(self, topic: str, msgtype: str, qos: list[Qos] | None = None) -> Any:
        request = _AddTopic(topic, msgtype, qos)
        self._queue.append((request,))
        self._wake.set()
        request.done.wait()
        if request.error is not None:
            raise BagError(str(request.error))
        return request.result

    def put(self, connection: Any, timestamp_ns: int, data: bytes) -> None:
        self._queue.append((connection, timestamp_ns, data))

    def _drain(self) -> None:
        queue, writer = self._queue, self._writer
        while queue:
            item = queue.popleft()
            if len(item) == 1:
                request = item[0]
                try:
                    request.result = writer.add_topic(*request.args)
                except Exception as err:  # an unknown type: the caller logs it
                    request.error = err
                request.done.set()
            else:
                writer.write(*item)

    def _run(self) -> None:
        try:
            self._writer.open()
        except BaseException as err:
            self.error = err
            self._opened.set()
            return
        self._opened.set()
        next_flush = time.monotonic() + self.flush_period_s
        try:
            while not self._stop:
                self._wake.wait(min(0.02, self.flush_period_s))
                self._wake.clear()
                self._drain()
                if time.monotonic() >= next_flush:
                    self._writer.flush()
                    next_flush = time.monotonic() + self.flush_period_s
            self._drain()
            self._writer.close()
        except BaseException as err:  # a full disk: keep the error for close()
            self.error = err
            with contextlib.suppress(Exception):
                self._writer.abort()

    def close(self) -> None:
        """Write everything queued, then close the bag (metadata.yaml, MCAP summary)."""
        self._stop = True
        self._wake.set()
        self._thread.join()
        if self.error is not None:
            raise BagError(f"writing the bag failed: {self.error}")


# ---------------------------------------------------------------------------------------------
# repair

@dataclass
class Salvage:
    """What a damaged storage file still holds."""
    storage: str
    schemas: dict[int, tuple[str, str, str]] = field(default_factory=dict)      # id -> (type, encoding, text)
    channels: dict[int, tuple[int, str, str, bytes]] = field(default_factory=dict)   # id -> (schema, topic, enc, meta)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)        # (channel, log time ns, data)
    hashes: dict[str, str] = field(default_factory=dict)                         # type -> RIHS01 (sqlite3)
    qos: dict[int, str] = field(default_factory=dict)                            # channel -> offered QoS YAML
    stopped: str = ""                                                             # why reading stopped early


def _mcap_records(data: bytes, start: int, end: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of every complete record in data[start:end]; stops at a truncated one."""
    pos = start
    while pos + 9 <= end:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if pos + 9 + length > end:
            return
        yield op, data[pos + 9:pos + 9 + length]
        pos += 9 + length


def _string(body: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", body, pos)
    return body[pos + 4:pos + 4 + n].decode(), pos + 4 + n


def _take_record(s: Salvage, op: int, body: bytes) -> None:
    if op == OP_SCHEMA:
        (sid,) = struct.unpack_from("<H", body, 0)
        name, pos = _string(body, 2)
        enc, pos = _string(body, pos)
        (n,) = struct.unpack_from("<I", body, pos)
        s.schemas[sid] = (name, enc, body[pos + 4:pos + 4 + n].decode())
    elif op == OP_CHANNEL:
        cid, sid = struct.unpack_from("<HH", body, 0)
        topic, pos = _string(body, 4)
        enc, pos = _string(body, pos)
        (n,) = struct.unpack_from("<I", body, pos)
        meta = body[pos + 4:pos + 4 + n]
        s.channels[cid] = (sid, topic, enc, meta)
        if meta:   # a map of strings: rosbag2 keeps offered_qos_profiles there
            mpos = 0
            while mpos < len(meta):
                key, mpos = _string(meta, mpos)
                value, mpos = _string(meta, mpos)
                if key == "offered_qos_profiles":
                    s.qos[cid] = value
    elif op == OP_MESSAGE:
        cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", body, 0)
        s.messages.append((cid, log_time, bytes(body[22:])))


def salvage_mcap(path: Path) -> Salvage:
    s = Salvage("mcap")
    data = path.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise BagError(f"{path} is not an MCAP file (no MCAP magic)")
    pos = len(MCAP_MAGIC)
    for op, body in _mcap_records(data, pos, len(data)):
        pos += 9 + len(body)
        if op == OP_CHUNK:
            _start, _end, size, _crc = struct.unpack_from("<QQQI", body, 0)
            comp, cpos = _string(body, 28)
            (clen,) = struct.unpack_from("<Q", body, cpos)
            records = body[cpos + 8:cpos + 8 + clen]
            if comp == "zstd":   # what ros2 bag record writes by default
                records = zstd.decompress(records)
            elif comp:
                raise BagError(f"{path}: chunks compressed with {comp!r} are not supported by the repair")
            for inner_op, inner in _mcap_records(records, 0, len(records)):
                _take_record(s, inner_op, inner)
        else:
            _take_record(s, op, body)
    if pos < len(data) and not data.endswith(MCAP_MAGIC):
        s.stopped = f"{len(data) - pos} bytes after the last complete record were dropped"
    return s


def salvage_sqlite3(path: Path) -> Salvage:
    s = Salvage("sqlite3")
    with tempfile.TemporaryDirectory() as tmp:
        # a copy with its journal, so that SQLite can roll back a half-written transaction without
        # touching the damaged bag
        copy = Path(tmp) / path.name
        for suffix in ("", "-journal", "-wal", "-shm"):
            side = path.with_name(path.name + suffix)
            if side.exists():
                shutil.copy2(side, copy.with_name(copy.name + suffix))
        try:
            conn = sqlite3.connect(copy)
            types = {row[0]: row[1:] for row in conn.execute(
                "SELECT topic_type, encoding, encoded_message_definition, type_description_hash "
                "FROM message_definitions")}
            sids: dict[str, int] = {}
            for name, (enc, text, digest) in types.items():
                sids[name] = len(sids) + 1
                s.schemas[sids[name]] = (name, enc, text)
                s.hashes[name] = digest
            for tid, topic, msgtype, fmt, qos, digest in conn.execute(
                    "SELECT id, name, type, serialization_format, offered_qos_profiles, type_description_hash "
                    "FROM topics"):
                if msgtype not in sids:
                    sids[msgtype] = len(sids) + 1
                    s.schemas[sids[msgtype]] = (msgtype, "", "")
                s.hashes.setdefault(msgtype, digest)
                s.channels[tid] = (sids[msgtype], topic, fmt, b"")
                s.qos[tid] = qos
            s.messages = [(tid, ts, bytes(data)) for tid, ts, data in conn.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY id")]
            conn.close()
        except sqlite3.DatabaseError as err:
            raise BagError(f"{path} is not a readable sqlite3 bag: {err}") from None
    return s


def storage_files(bag: Path) -> list[Path]:
    """The storage files of a bag folder (or the file itself)."""
    if bag.is_file():
        return [bag]
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag")
    files = sorted(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
    if not files:
        raise BagError(f"{bag}: no .mcap or .db3 file in it")
    return files


@dataclass(frozen=True)
class RepairResult:
    out: Path
    storage: str
    messages: int
    topics: dict[str, int]
    notes: tuple[str, ...]


def repair(bag: Path | str, out: Path | str | None = None) -> RepairResult:
    """Write every message that reached the disk into a new, complete bag at `out`
    (default: `<bag>-repaired`), in the same storage format."""
    bag = Path(bag)
    out = Path(out) if out else bag.with_name(bag.name.rstrip("/") + "-repaired")
    if out.exists():
        raise BagError(f"{out} exists already; give another --out")
    parts = []
    for f in storage_files(bag):
        parts.append(salvage_mcap(f) if f.suffix == ".mcap" else salvage_sqlite3(f))
    storage = parts[0].storage
    notes: list[str] = []
    topics: dict[str, int] = {}
    total = 0
    writer = DurableWriter(out, storage)
    writer.open()
    try:
        for part in parts:
            if part.stopped:
                notes.append(part.stopped)
            conns = {}
            for cid, (sid, topic, enc, _meta) in sorted(part.channels.items()):
                msgtype, _fmt, text = part.schemas.get(sid, ("", "", ""))
                digest = part.hashes.get(msgtype, "")
                if not digest:
                    try:
                        digest = typestore().hash_rihs01(msgtype)
                    except KeyError:
                        notes.append(f"{topic}: type {msgtype!r} unknown to ROS 2 Jazzy; topic left out")
                        continue
                if not text:
                    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
                qos = parse_qos(part.qos[cid]) if part.qos.get(cid) else []
                key = (topic, msgtype)
                existing = next((c for c in writer.connections if (c.topic, c.msgtype) == key), None)
                conns[cid] = existing or writer.add_connection(topic, msgtype, msgdef=text, rihs01=digest,
                                                               serialization_format=enc or "cdr",
                                                               offered_qos_profiles=qos)
            for cid, ts, data in part.messages:
                conn = conns.get(cid)
                if conn is None:
                    continue
                writer.write(conn, ts, data)
                topics[conn.topic] = topics.get(conn.topic, 0) + 1
                total += 1
        writer.close()
    except BaseException:
        writer.abort()
        raise
    return RepairResult(out, storage, total, topics, tuple(notes))


# ---------------------------------------------------------------------------------------------
# reading

@contextmanager
def open_reader(bag: Path | str) -> Iterator[AnyReader]:
    """`with open_reader(bag) as reader:` an opened rosbags AnyReader for a rosbag2 bag (MCAP or
    sqlite3, from hop-record or
    `ros2 bag record`); a clear BagError for anything else."""
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f"{bag}: no such file or folder")
    if bag.is_dir() and not (bag / "metadata.yaml").exists():
        has_storage = any(p.suffix in (".mcap", ".db3") for p in bag.iterdir())
        hint = f"; if the recorder was killed, run `hop-bag repair {bag}` first" if has_storage else ""
        raise BagError(f"{bag}: not a rosbag2 bag (no metadata.yaml){hint}")
    reader = AnyReader([bag], default_typestore=typestore())
    try:
        reader.open()
    except Exception as err:  # rosbags raises several error types for a file that is not a bag
        raise BagError(f"{bag}: not a readable rosbag2 bag: {err}") from None
    try:
        yield reader
    finally:
        reader.close()
