# SPDX-License-Identifier: Apache-2.0
"""The plain records every bag module shares: errors, QoS, topics, messages."""
from __future__ import annotations

from dataclasses import dataclass, field

INFINITE_NS = 2**63 - 1

# rosbag2 writes QoS policies as the rmw enum values (older bags) or as their names.
_POLICIES = {
    'history': ['system_default', 'keep_last', 'keep_all', 'unknown'],
    'reliability': ['system_default', 'reliable', 'best_effort', 'unknown', 'best_available'],
    'durability': ['system_default', 'transient_local', 'volatile', 'unknown',
                   'best_available'],
    'liveliness': ['system_default', 'automatic', 'manual_by_node', 'manual_by_topic',
                   'unknown', 'best_available'],
}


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


def _policy(kind: str, value: object) -> str:
    names = _POLICIES[kind]
    if isinstance(value, bool):
        return 'unknown'
    if isinstance(value, int):
        return names[value] if 0 <= value < len(names) else 'unknown'
    text = str(value).strip().lower()
    return text if text in names else 'unknown'


def _duration_ns(value: object) -> int:
    if isinstance(value, dict):
        total = int(value.get('sec', 0)) * 10**9 + int(value.get('nsec', 0))
        return min(max(total, 0), INFINITE_NS)
    if isinstance(value, int) and not isinstance(value, bool):
        return min(max(value, 0), INFINITE_NS)
    return INFINITE_NS


def parse_qos_profiles(value: object) -> list[QosSpec]:
    """Read offered_qos_profiles as rosbag2 stores them: a YAML string or a list.

    Raises ValueError on text that is not such a list; empty text is an empty list.
    """
    import yaml
    if value is None:
        return []
    if isinstance(value, (bytes, str)):
        text = value.decode() if isinstance(value, bytes) else value
        if not text.strip():
            return []
        value = yaml.safe_load(text)
    if value in (None, '', []):
        return []
    if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
        raise ValueError(f'offered_qos_profiles is not a list of profiles: {value!r:.80}')
    specs = []
    for item in value:
        depth = item.get('depth', 0)
        specs.append(QosSpec(
            reliability=_policy('reliability', item.get('reliability', 0)),
            durability=_policy('durability', item.get('durability', 0)),
            history=_policy('history', item.get('history', 0)),
            depth=int(depth) if isinstance(depth, int) else 0,
            deadline_ns=_duration_ns(item.get('deadline')),
            lifespan_ns=_duration_ns(item.get('lifespan')),
            liveliness=_policy('liveliness', item.get('liveliness', 0)),
            liveliness_lease_ns=_duration_ns(item.get('liveliness_lease_duration'))))
    return specs


def normalize_type(name: str) -> str:
    """Return 'pkg/msg/Name' for the old 'pkg/Name' spelling of early rosbag2 bags."""
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 and all(parts) else name


@dataclass
class TopicInfo:
    """One topic of a bag: its type and QoS, and how many messages its storage holds."""

    name: str
    msgtype: str
    qos: list[QosSpec] = field(default_factory=list)
    count: int = 0


@dataclass
class Message:
    """One recorded message (serialized CDR)."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


@dataclass
class Definition:
    """A type's definition as a bag carries it (MCAP schema, sqlite3 message_definitions)."""

    msgtype: str
    encoding: str  # ros2msg, ros2idl, or '' where the bag has none
    text: str
