"""ROS-free rosbag2 input and output on top of the `rosbags` library.

Writes rosbag2 version 9 (what `ros2 bag` writes on Jazzy) in mcap or sqlite3, flushes
regularly so that a killed writer leaves readable data, and reads bags written by
`ros2 bag record` or by us. Every expected failure (missing, truncated, corrupt bag,
metadata that promises absent messages) is raised as `BagError` with a message naming it.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
import os
from pathlib import Path
import struct
import time

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.errors import ReaderError, WriterError

STORAGES = ('mcap', 'sqlite3')
INFINITE_NS = 2**63 - 1
MCAP_MAGIC = b'\x89MCAP0\r\n'


class BagError(Exception):
    """An expected problem with a bag; the message names it for the user."""


@dataclass(frozen=True)
class QosSpec:
    """The QoS policies a publisher offered, in rosbag2's vocabulary (all durations ns)."""

    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'
    depth: int = 10
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_ns: int = INFINITE_NS


SENSOR_QOS = QosSpec(reliability='best_effort', depth=5)
RELIABLE_QOS = QosSpec()


def _qos_time(nanoseconds: int) -> QosTime:
    # rosbag2 writes an infinite duration as RMW_DURATION_INFINITE split in sec and nsec.
    nanoseconds = min(max(int(nanoseconds), 0), INFINITE_NS)
    return QosTime(nanoseconds // 10**9, nanoseconds % 10**9)


def _time_ns(value: QosTime) -> int:
    return min(value.sec * 10**9 + value.nsec, INFINITE_NS)


def _enum(kind: type, name: str):
    try:
        return kind[name.upper()]
    except KeyError:
        return kind['UNKNOWN']


def to_rosbags_qos(spec: QosSpec) -> Qos:
    """Convert a QosSpec to the rosbags Qos tuple stored in offered_qos_profiles."""
    return Qos(
        history=_enum(QosHistory, spec.history),
        depth=int(spec.depth),
        reliability=_enum(QosReliability, spec.reliability),
        durability=_enum(QosDurability, spec.durability),
        deadline=_qos_time(spec.deadline_ns),
        lifespan=_qos_time(spec.lifespan_ns),
        liveliness=_enum(QosLiveliness, spec.liveliness),
        liveliness_lease_duration=_qos_time(spec.liveliness_lease_ns),
        avoid_ros_namespace_conventions=False,
    )


def from_rosbags_qos(qos: Qos) -> QosSpec:
    """Convert a rosbags Qos tuple (from a bag) to a QosSpec."""
    return QosSpec(
        reliability=qos.reliability.name.lower(),
        durability=qos.durability.name.lower(),
        history=qos.history.name.lower(),
        depth=int(qos.depth),
        deadline_ns=_time_ns(qos.deadline),
        lifespan_ns=_time_ns(qos.lifespan),
        liveliness=qos.liveliness.name.lower(),
        liveliness_lease_ns=_time_ns(qos.liveliness_lease_duration),
    )


@dataclass
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    qos: list[QosSpec] = field(default_factory=list)
    count: int = 0


@lru_cache(maxsize=1)
def jazzy_typestore():
    """Return the rosbags typestore of ROS 2 Jazzy (message definitions and hashes)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _ament_msg_file(msgtype: str) -> Path | None:
    pkg, _, name = msgtype.split('/')
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(pkg)) / 'msg' / f'{name}.msg'
    except Exception:  # noqa: BLE001 - ament index absent or package unknown
        return None
    return path if path.is_file() else None


def message_definition(msgtype: str) -> tuple[str, str]:
    """Return (ros2msg definition text, RIHS01 hash) of a type for the bag's schema.

    The built-in Jazzy typestore knows every common_interfaces type; other types are read
    from their installed .msg files (found through the ament index), dependencies included.
    """
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        from rosbags.typesys import get_types_from_msg
        path = _ament_msg_file(msgtype) if msgtype.count('/') == 2 else None
        if path is None:
            raise BagError(f'unknown message type {msgtype!r}: not in the Jazzy typestore and '
                           'no installed .msg file describes it')
        store.register(get_types_from_msg(path.read_text(), msgtype))
    try:
        msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
        return msgdef, store.hash_rihs01(msgtype)
    except Exception as err:  # noqa: BLE001
        raise BagError(f'cannot describe message type {msgtype!r}: {err}') from None


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split argv into (our arguments, argv for rclpy.init with only the --ros-args parts).

    rclpy's remove_ros_args would also eat a bare `from:=to` (rcl's deprecated remap
    syntax), which is exactly how --remap takes its rules, so the split is done here.
    """
    ours, ros = [], [argv[0]] if argv else []
    inside = False
    for arg in argv[1:]:
        if arg == '--ros-args':
            inside = True
            ros.append(arg)
        elif inside and arg == '--':
            inside = False
            ros.append(arg)
        elif inside:
            ros.append(arg)
        else:
            ours.append(arg)
    return ours, ros


def import_message_type(msgtype: str) -> type:
    """Return the Python class of 'pkg/msg/Name' by importing pkg.msg (rclpy's route)."""
    import importlib
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        raise BagError(f'malformed message type name {msgtype!r} (want pkg/msg/Name)')
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f'unknown message type {msgtype!r}: no Python module {pkg}.{kind} '
                       f'with class {name} is installed') from None


class BagWriter:
    """Write a rosbag2 bag (mcap or sqlite3) message by message, flushed regularly.

    A writer that dies without close() leaves all flushed messages readable: mcap chunks
    are closed and written to disk every `flush_interval` seconds, sqlite3 commits as often.
    Only close() writes metadata.yaml.
    """

    def __init__(self, path: str | Path, storage: str = 'mcap', compress: bool = False,
                 flush_interval: float = 0.5) -> None:
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}; choose one of {", ".join(STORAGES)}')
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'output {self.path} exists already; choose another name')
        plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
        self.storage = storage
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        if compress:
            if storage != 'mcap':
                raise BagError('compression is offered for mcap only (zstd chunks)')
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise BagError(f'cannot create bag {self.path}: {err}') from None
        self.flush_interval = flush_interval
        self._connections: dict[str, object] = {}
        self._last_flush = time.monotonic()
        self._dirty = False
        self.counts: dict[str, int] = {}
        self.closed = False

    def add_topic(self, name: str, msgtype: str, qos: Sequence[QosSpec] = ()) -> None:
        """Declare a topic before writing to it; `qos` is what its publishers offered."""
        if name in self._connections:
            return
        msgdef, rihs01 = message_definition(msgtype)
        self._connections[name] = self._writer.add_connection(
            name, msgtype, msgdef=msgdef, rihs01=rihs01,
            offered_qos_profiles=[to_rosbags_qos(q) for q in qos])
        self.counts[name] = 0
        self._dirty = True

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a string in metadata.yaml's custom_data (rosbag2 version >= 6)."""
        self._writer.set_custom_data(key, value)

    @property
    def topics(self) -> list[str]:
        return list(self._connections)

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message received at stamp_ns (ns since epoch)."""
        try:
            connection = self._connections[topic]
        except KeyError:
            raise BagError(f'topic {topic!r} was not added to the bag') from None
        self._writer.write(connection, int(stamp_ns), bytes(data))
        self.counts[topic] += 1
        self._dirty = True
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Put everything written so far on disk in a form a reader can recover."""
        self._last_flush = time.monotonic()
        storage = self._writer.storage
        if storage is None or not self._dirty:
            return
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
            os.fsync(storage.bio.fileno())
        else:
            storage.conn.commit()
        self._dirty = False

    def close(self) -> None:
        """Finish the storage file and write metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class Message:
    """One recorded message."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


def _storage_files(path: Path) -> list[Path]:
    return sorted([*path.glob('*.mcap'), *path.glob('*.db3')])


class BagReader:
    """Open and validate a rosbag2 bag (directory, or a bare .mcap / .db3 file).

    A directory without metadata.yaml (a recorder killed hard) is recovered by reading
    the storage file itself; `recovered` then says how. With `recover=True` a truncated
    mcap is salvaged record by record even when metadata.yaml exists.
    """

    def __init__(self, path: str | Path, recover: bool = False) -> None:
        self.path = Path(path)
        self.recovered: str | None = None
        self.topics: dict[str, TopicInfo] = {}
        self.start_ns = 0
        self.end_ns = 0
        self._salvaged: list[Message] | None = None
        self._reader: Reader | None = None
        if not self.path.exists():
            raise BagError(f'no bag at {self.path}: the path does not exist')
        target = self.path
        if self.path.is_dir() and not (self.path / 'metadata.yaml').exists():
            files = _storage_files(self.path)
            if not files:
                raise BagError(f'{self.path} is not a bag: no metadata.yaml and no .mcap or '
                               '.db3 storage file in it')
            target = files[0]
            self.recovered = (f'{self.path} has no metadata.yaml (recorder killed?): '
                              f'read {target.name} directly')
        try:
            self._open(target, recover)
        except BagError:
            raise
        except (ReaderError, OSError, KeyError, ValueError, TypeError, struct.error,
                IndexError) as err:
            raise BagError(f'cannot read bag {self.path}: {describe_error(err)}') from None
        self._validate()

    # -- opening --------------------------------------------------------------------------
    def _open(self, target: Path, recover: bool) -> None:
        try:
            reader = Reader(target)
            reader.open()
        except ReaderError as err:
            mcap = self._mcap_file(target)
            if mcap is None or not (recover or self.recovered):
                hint = (' (pass --recover to salvage its complete records)'
                        if mcap is not None else '')
                raise BagError(f'cannot read bag {self.path}: {describe_error(err)}{hint}'
                               ) from None
            self._salvage(mcap, describe_error(err))
            return
        self._reader = reader
        for conn in reader.connections:
            info = self.topics.setdefault(conn.topic, TopicInfo(conn.topic, conn.msgtype))
            info.count += conn.msgcount
            if not info.qos:
                info.qos = [from_rosbags_qos(q) for q in conn.ext.offered_qos_profiles]
        self.start_ns = reader.start_time if reader.message_count else 0
        self.end_ns = reader.end_time - 1 if reader.message_count else 0

    def _mcap_file(self, target: Path) -> Path | None:
        if target.suffix == '.mcap':
            return target
        if target.is_dir():
            files = [f for f in _storage_files(target) if f.suffix == '.mcap']
            return files[0] if files else None
        return None

    def _salvage(self, mcap: Path, reason: str) -> None:
        messages, topics, complete = salvage_mcap(mcap)
        self._salvaged = messages
        self.topics = topics
        note = f'salvaged {len(messages)} complete messages from {mcap.name} ({reason}'
        note += ')' if complete else '; the writer never finished the file)'
        self.recovered = f'{self.recovered}; {note}' if self.recovered else note
        if messages:
            self.start_ns = messages[0].stamp_ns
            self.end_ns = messages[-1].stamp_ns

    def _validate(self) -> None:
        if self._reader is None:
            return
        storages = getattr(self._reader.storage, 'storages', None)
        if storages is None:
            return
        # metadata.yaml is what `ros2 bag info` shows; the storage is what replays.
        held: dict[str, int] = {}
        for storage in storages:
            for conn in storage.connections:
                held[conn.topic] = held.get(conn.topic, 0) + conn.msgcount
        short = [f'{name} promises {info.count}, storage holds {held.get(name, 0)}'
                 for name, info in self.topics.items() if held.get(name, 0) < info.count]
        if short:
            raise BagError(f'bag {self.path}: metadata.yaml promises messages that are absent '
                           f'from the storage file ({"; ".join(short)})')

    # -- reading --------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)

    def messages(self, topics: Sequence[str] | None = None,
                 start_ns: int | None = None) -> Iterator[Message]:
        """Yield messages in timestamp order, optionally only some topics, from start_ns."""
        wanted = set(topics) if topics is not None else None
        if self._salvaged is not None:
            for msg in self._salvaged:
                if (wanted is None or msg.topic in wanted) and (
                        start_ns is None or msg.stamp_ns >= start_ns):
                    yield msg
            return
        assert self._reader is not None
        conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if not conns:
            return
        try:
            for conn, stamp, data in self._reader.messages(conns, start=start_ns):
                yield Message(conn.topic, conn.msgtype, stamp, data)
        except (ReaderError, OSError, struct.error, ValueError, KeyError, IndexError) as err:
            raise BagError(f'bag {self.path} is corrupt while reading: {describe_error(err)}'
                           ) from None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def describe_error(err: BaseException) -> str:
    """Turn a reader exception into words; a bare struct or key error says little."""
    text = str(err) or type(err).__name__
    if isinstance(err, struct.error) or 'Truncated' in text or 'end magic' in text:
        return f'storage file is truncated or corrupt ({text})'
    if 'magic' in text.lower():
        return f'not an mcap file or corrupt header ({text})'
    if 'file is not a database' in text or 'malformed' in text:
        return f'sqlite3 storage is corrupt ({text})'
    return text


def _u16(buf: bytes, at: int) -> int:
    return struct.unpack_from('<H', buf, at)[0]


def _u32(buf: bytes, at: int) -> int:
    return struct.unpack_from('<I', buf, at)[0]


def _u64(buf: bytes, at: int) -> int:
    return struct.unpack_from('<Q', buf, at)[0]


def _string(buf: bytes, at: int) -> tuple[str, int]:
    size = _u32(buf, at)
    return buf[at + 4:at + 4 + size].decode(), at + 4 + size


def _records(buf: bytes, at: int, end: int) -> Iterator[tuple[int, bytes]]:
    """Yield complete (opcode, body) records; stop quietly at a cut-off one."""
    while at + 9 <= end:
        opcode = buf[at]
        size = _u64(buf, at + 1)
        if at + 9 + size > end:
            raise EOFError
        yield opcode, buf[at + 9:at + 9 + size]
        at += 9 + size


def salvage_mcap(path: Path) -> tuple[list[Message], dict[str, TopicInfo], bool]:
    """Read every complete record of an mcap file, even one cut off mid-write.

    Returns (messages in timestamp order, topics, whether the file ended cleanly).
    """
    from rosbags.rosbag2.storage_mcap import decompress, get_qos
    buf = path.read_bytes()
    if buf[:8] != MCAP_MAGIC:
        raise BagError(f'{path} is not an mcap file (bad magic bytes)')
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    topics: dict[str, TopicInfo] = {}
    messages: list[Message] = []

    def handle(opcode: int, body: bytes) -> None:
        if opcode == 0x03:
            schemas[_u16(body, 0)] = _string(body, 2)[0]
        elif opcode == 0x04:
            cid, sid = _u16(body, 0), _u16(body, 2)
            topic, at = _string(body, 4)
            _, at = _string(body, at)
            meta = body[at:at + 4 + _u32(body, at)]
            msgtype = schemas.get(sid, '')
            channels[cid] = (topic, msgtype)
            info = topics.setdefault(topic, TopicInfo(topic, msgtype))
            try:
                info.qos = [from_rosbags_qos(q) for q in get_qos(meta)]
            except Exception:  # noqa: BLE001 - QoS metadata is optional for replay
                info.qos = []
        elif opcode == 0x05:
            cid = _u16(body, 0)
            if cid in channels:
                topic, msgtype = channels[cid]
                messages.append(Message(topic, msgtype, _u64(body, 6), bytes(body[22:])))
                topics[topic].count += 1
        elif opcode == 0x06:
            size, crc = _u64(body, 16), _u32(body, 24)
            compression, at = _string(body, 28)
            length = _u64(body, at)
            inner = decompress(body[at + 8:at + 8 + length], compression, size, crc)
            for sub in _records(inner, 0, len(inner)):
                handle(*sub)

    complete = True
    try:
        for opcode, body in _records(buf, 8, len(buf)):
            if opcode in (0x02, 0x0F):  # data end or footer: the summary follows
                break
            handle(opcode, body)
        else:
            complete = False
    except EOFError:
        complete = False
    except (struct.error, UnicodeDecodeError, ReaderError, ValueError) as err:
        complete = False
        if not messages:
            raise BagError(f'{path} is corrupt: {err}') from None
    messages.sort(key=lambda m: m.stamp_ns)
    return messages, topics, complete


@dataclass
class ReplayStats:
    """What one pass of a replay published."""

    counts: dict[str, int] = field(default_factory=dict)
    bag_seconds: float = 0.0
    wall_seconds: float = 0.0
    stopped: bool = False

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def replay(messages: Iterable[Message], publish: Callable[[Message], None], origin_ns: int,
           rate: float = 1.0, *, clock_period: float = 0.0,
           publish_clock: Callable[[int], None] | None = None,
           wait: Callable[[float], bool] | None = None,
           now: Callable[[], float] = time.monotonic,
           on_progress: Callable[[int], None] | None = None) -> ReplayStats:
    """Publish messages at their recorded pace divided by `rate`.

    Every message is scheduled against one monotonic start (bag time origin_ns maps to
    the wall time of the call), so sleeping late once never accumulates into drift.
    `wait(seconds)` sleeps and returns True when the replay must stop; `publish_clock(ns)`
    is called every clock_period wall seconds with the bag time at that moment.
    """
    if rate <= 0:
        raise BagError(f'rate must be > 0, got {rate}')
    wait = wait or (lambda seconds: bool(time.sleep(seconds)))
    stats = ReplayStats()
    start = now()
    next_clock = start if publish_clock and clock_period > 0 else None
    last_ns = origin_ns

    def bag_now() -> int:
        return origin_ns + int((now() - start) * rate * 1e9)

    for msg in messages:
        target = start + (msg.stamp_ns - origin_ns) / rate / 1e9
        while True:
            current = now()
            if next_clock is not None and next_clock <= current:
                # Never ahead of the message still to come, even when woken late.
                publish_clock(min(bag_now(), msg.stamp_ns))
                next_clock += clock_period
                if next_clock < current:  # fell behind: skip ticks rather than burst
                    next_clock = current + clock_period
                continue
            due = target if next_clock is None else min(target, next_clock)
            if due <= current:
                break
            if wait(due - current):
                stats.stopped = True
                break
        if stats.stopped:
            break
        publish(msg)
        stats.counts[msg.topic] = stats.counts.get(msg.topic, 0) + 1
        last_ns = msg.stamp_ns
        if on_progress is not None:
            on_progress(msg.stamp_ns)
    if next_clock is not None and not stats.stopped:
        publish_clock(last_ns)
    stats.bag_seconds = (last_ns - origin_ns) / 1e9
    stats.wall_seconds = now() - start
    return stats
