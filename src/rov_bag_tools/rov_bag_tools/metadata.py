# SPDX-License-Identifier: Apache-2.0
"""Read a rosbag2 metadata.yaml of any version (1 to 9) without trusting it.

The file is what `ros2 bag info` shows; the storage is what replays. Early versions
name types `pkg/Type`, keep no QoS, or keep QoS as a YAML string; later ones add the
split files, compression, custom data and type hashes. Everything optional is optional.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rov_bag_tools.bagtypes import BagError, normalize_type, parse_qos_profiles, QosSpec


@dataclass
class MetaTopic:
    """A topic as metadata.yaml describes it."""

    name: str
    msgtype: str
    count: int
    qos: list[QosSpec] = field(default_factory=list)
    serialization_format: str = 'cdr'


@dataclass
class BagMetadata:
    """The parts of metadata.yaml the tools use."""

    version: int
    storage: str
    files: list[str]
    start_ns: int
    duration_ns: int
    message_count: int
    topics: dict[str, MetaTopic]
    compression_format: str = ''
    compression_mode: str = ''
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ''


def _int(value: Any, what: str) -> int:
    if isinstance(value, dict):
        value = value.get('nanoseconds', value.get('nanoseconds_since_epoch', 0))
    try:
        return int(value or 0)
    except (TypeError, ValueError):
        raise BagError(f'metadata.yaml: {what} is not a number ({value!r})') from None


def read_metadata(path: Path) -> BagMetadata:
    """Parse path (a metadata.yaml); raises BagError naming what is wrong."""
    import yaml
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise BagError(f'cannot read {path}: {err}') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{path} is not rosbag2 metadata (no rosbag2_bagfile_information)')
    topics = {}
    for entry in info.get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata') or {}
        name = meta.get('name')
        if not name:
            continue
        try:
            qos = parse_qos_profiles(meta.get('offered_qos_profiles'))
        except ValueError:
            qos = []
        topics[name] = MetaTopic(name, normalize_type(str(meta.get('type', ''))),
                                 _int(entry.get('message_count'), f'{name} message_count'),
                                 qos, str(meta.get('serialization_format') or 'cdr'))
    custom = info.get('custom_data') or {}
    return BagMetadata(
        version=_int(info.get('version'), 'version'),
        storage=str(info.get('storage_identifier') or ''),
        files=[str(f) for f in info.get('relative_file_paths') or []],
        start_ns=_int(info.get('starting_time'), 'starting_time'),
        duration_ns=_int(info.get('duration'), 'duration'),
        message_count=_int(info.get('message_count'), 'message_count'),
        topics=topics,
        compression_format=str(info.get('compression_format') or ''),
        compression_mode=str(info.get('compression_mode') or '').lower(),
        custom_data={str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict)
        else {},
        ros_distro=str(info.get('ros_distro') or ''))
