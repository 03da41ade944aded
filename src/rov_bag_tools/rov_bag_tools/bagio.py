# SPDX-License-Identifier: Apache-2.0
"""ROS-free rosbag2 input and output: the writer, the replay schedule, the shared names.

Writes rosbag2 version 9 (what `ros2 bag` writes on Jazzy) in mcap or sqlite3 with the
`rosbags` writer, flushing regularly so that a killed writer leaves readable data. Reading
is `BagReader` (bag_reader.py: sqlite3 through the stdlib, MCAP through the `mcap`
package), which reads bags of every rosbag2 version written by `ros2 bag record` or by
us. Every expected failure (missing, truncated, corrupt bag, metadata that promises
absent messages) is raised as `BagError` with a message naming it.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
import os
from pathlib import Path
import time

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.errors import WriterError

from rov_bag_tools.bag_reader import BagReader
from rov_bag_tools.bagtypes import (
    BagError,
    INFINITE_NS,
    Message,
    QosSpec,
    RELIABLE_QOS,
    SENSOR_QOS,
    TopicInfo,
)
from rov_bag_tools.mcap_storage import McapFile, McapFormatError

__all__ = ['BagError', 'BagReader', 'BagWriter', 'import_message_type', 'INFINITE_NS',
           'jazzy_typestore', 'Message', 'QosSpec', 'RELIABLE_QOS', 'replay',
           'salvage_mcap', 'SENSOR_QOS', 'split_ros_args', 'TopicInfo']

STORAGES = ('mcap', 'sqlite3')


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


def salvage_mcap(path: Path) -> tuple[list[Message], dict[str, TopicInfo], bool]:
    """Read every readable message of an mcap file, even one cut off or damaged.

    Returns (messages in timestamp order, topics, whether the writer finished the file).
    """
    try:
        handle = McapFile(Path(path))
    except McapFormatError as err:
        raise BagError(f'{path}: {err}') from None
    content = handle.content
    topics: dict[str, TopicInfo] = {}
    for cid, channel in content.channels.items():
        schema = content.schemas.get(channel.schema_id)
        info = topics.setdefault(channel.topic, TopicInfo(
            channel.topic, schema.name if schema is not None else ''))
        info.count += content.counts.get(cid, 0)
    names = {cid: (c.topic, topics[c.topic].msgtype) for cid, c in content.channels.items()}
    messages = [Message(*names[cid], stamp, data)
                for stamp, cid, data in handle.messages(list(names))]
    handle.close()
    return messages, topics, content.complete and not content.problems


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
