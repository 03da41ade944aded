# SPDX-License-Identifier: Apache-2.0
"""Describe a rosbag2 bag like `ros2 bag info`, with the counts read from its storage.

Storage, metadata version, duration, start and end, files, compression, and per topic
its type, message count, QoS and whether it can be decoded (Jazzy types or the bag's
own definitions) and played here (a Python module for the type is installed). Where
metadata.yaml disagrees with the storage it says so; a damaged bag is described as far
as it can be read, with what is lost, and the exit status is then 3 (2: not a bag).
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from datetime import datetime, UTC
import sys

from rov_common.entry import tool_main

from rov_bag_tools.bagio import (
    BagError,
    BagReader,
    import_message_type,
    jazzy_typestore,
    QosSpec,
)


def _size(count: float) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if count < 1024 or unit == 'GiB':
            return f'{count:.1f} {unit}' if unit != 'B' else f'{int(count)} B'
        count /= 1024
    return f'{count:.1f} GiB'


def _stamp(ns: int) -> str:
    when = datetime.fromtimestamp(ns / 1e9, tz=UTC)
    return f'{when:%Y-%m-%d %H:%M:%S}.{ns % 10**9:09d} UTC ({ns // 10**9}.{ns % 10**9:09d})'


def _qos(profiles: Sequence[QosSpec]) -> str:
    if not profiles:
        return 'none recorded'
    return '; '.join(f'{q.reliability}, {q.durability}, {q.history} {q.depth}'
                     for q in profiles)


def describe(reader: BagReader, decode: bool = False) -> list[str]:
    """Return the report's lines."""
    meta = reader.metadata
    size = sum(f.size for f in reader.files)
    lines = [
        f'Bag:               {reader.path}',
        f'Storage id:        {reader.storage}',
        f'Metadata version:  {meta.version if meta else "none (no metadata.yaml)"}',
    ]
    if meta is not None and meta.ros_distro:
        lines.append(f'ROS distro:        {meta.ros_distro}')
    lines += [
        f'Files:             {len(reader.files)} ({_size(size)})',
        *(f'  {f.path.name}: {_size(f.size)}, {f.messages} messages'
          + (', zstd-compressed file' if f.file_compression else '')
          + ('' if f.complete else ', unfinished (no summary and footer)')
          for f in reader.files),
        f'Compression:       {reader.compression}',
        f'Duration:          {reader.duration_ns / 1e9:.9f} s',
    ]
    if reader.message_count:
        lines += [f'Start:             {_stamp(reader.start_ns)}',
                  f'End:               {_stamp(reader.end_ns)}']
    promised = sum(t.count for t in meta.topics.values()) if meta else None
    lines.append(f'Messages:          {reader.message_count} in the storage'
                 + (f', {promised} in metadata.yaml' if promised is not None else ''))
    store, undecodable = reader.typestore()
    jazzy = jazzy_typestore().fielddefs
    decoded: dict[str, int] = {}
    if decode:
        for msg in reader.messages():
            try:
                reader.decode(msg)
            except Exception:  # noqa: BLE001 - any decoding failure counts the same
                continue
            decoded[msg.topic] = decoded.get(msg.topic, 0) + 1
    lines.append(f'Topics:            {len(reader.topics)}')
    for name, info in sorted(reader.topics.items()):
        if info.msgtype in store.fielddefs:
            how = 'Jazzy types' if info.msgtype in jazzy else 'bag definition'
            decodable = f'yes ({how})'
        else:
            decodable = f'no ({undecodable.get(info.msgtype, "unknown type")})'
        if decode:
            decodable += f', {decoded.get(name, 0)}/{info.count} decoded'
        try:
            import_message_type(info.msgtype)
            playable = 'yes'
        except BagError:
            playable = f'no (no Python module {info.msgtype.split("/")[0]})'
        lines.append(f'  {name} | {info.msgtype} | {info.count} messages | QoS '
                     f'{_qos(info.qos)} | decodable: {decodable} | playable: {playable}')
    if reader.notes:
        lines.append('Metadata and storage disagree (nothing lost):')
        lines += [f'  {note}' for note in reader.notes]
    if reader.problems or reader.lost:
        lost = sum(reader.lost.values())
        lines.append(f'DAMAGED: {reader.message_count} messages readable'
                     + (f', {lost} lost: ' + ', '.join(
                         f'{t} {n}' for t, n in sorted(reader.lost.items())) if lost else ''))
        lines += [f'  {problem}' for problem in reader.problems]
    return lines


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='bag_info', description='Describe a rosbag2 bag (mcap or sqlite3, any '
        'metadata version) from its storage, like `ros2 bag info`. Exit status: 0 '
        'readable in full, 3 damaged or incomplete (described), 2 not a bag.')
    parser.add_argument('bag', help='bag folder (or a bare .mcap / .db3 file)')
    parser.add_argument('--decode', action='store_true',
                        help='also deserialize every message and count per topic those '
                        'that decode')
    return parser.parse_args(argv)


def main(args: list[str] | None = None) -> int:
    cli = parse_args(sys.argv[1:] if args is None else args[1:])
    # No ROS: SIGINT, SIGTERM and SIGHUP interrupt it (exit 128 + the signal).
    return tool_main(lambda tool: info(cli), ros=False)


def info(cli: argparse.Namespace) -> int:
    """Print the description of the bag; return the exit code."""
    try:
        # Opened as for salvage, so that a damaged bag is described as far as it reads.
        reader = BagReader(cli.bag, recover=True)
    except BagError as err:
        print(f'bag_info: error: {err}', file=sys.stderr)
        return 2
    with reader:
        try:
            print('\n'.join(describe(reader, cli.decode)), flush=True)
        except BagError as err:
            print(f'bag_info: error: {err}', file=sys.stderr)
            return 3
        if reader.problems or reader.lost:
            print(f'bag_info: {reader.path} is damaged or incomplete (see above)',
                  file=sys.stderr)
            return 3
    return 0


if __name__ == '__main__':
    sys.exit(main())
