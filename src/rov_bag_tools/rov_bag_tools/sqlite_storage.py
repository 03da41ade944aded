# SPDX-License-Identifier: Apache-2.0
"""Read rosbag2 sqlite3 storage files of every schema, with the stdlib sqlite3 module.

Schema 1 has topics(id, name, type, serialization_format); later ones add
offered_qos_profiles, type_description_hash, a `schema` table and the
`message_definitions` table. A `.db3.zstd` file (zstd FILE compression) is decompressed
into memory; with MESSAGE compression every row's data is a zstd frame.

The files are never written to: a database without a `-wal` file beside it is opened
`immutable`, because even a read-only open of a WAL-mode database creates `-shm` and
`-wal` files next to it (the shared test bags are WAL-mode and must stay untouched).
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
import sqlite3
from urllib.parse import quote

from rov_bag_tools.bagtypes import (
    BagError,
    Definition,
    normalize_type,
    parse_qos_profiles,
    QosSpec,
)


def zstd_decompress(data: bytes) -> bytes:
    """Decompress one or more zstd frames (frames need not state their content size)."""
    import zstandard
    out = []
    view = memoryview(data)
    while view:
        obj = zstandard.ZstdDecompressor().decompressobj()
        out.append(obj.decompress(view))
        rest = obj.unused_data
        if len(rest) >= len(view):
            break
        view = memoryview(rest)
    return b''.join(out)


class SqliteFile:
    """One .db3 (or .db3.zstd) file: its topics, counts, definitions and messages."""

    def __init__(self, path: Path, message_compression: str = '') -> None:
        self.path = path
        self.message_compression = message_compression
        try:
            self.conn = self._connect(path)
            self._read_tables()
        except sqlite3.DatabaseError as err:
            raise BagError(f'sqlite3 storage is corrupt ({path.name}: {err})') from None

    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        if path.name.endswith('.zstd'):
            try:
                raw = zstd_decompress(path.read_bytes())
            except Exception as err:  # noqa: BLE001 - zstandard raises its own ZstdError
                raise BagError(f'cannot decompress {path.name} (zstd): {err}') from None
            if raw[18:20] == b'\x02\x02':
                # A WAL-mode image: an in-memory database has no WAL, so read it as the
                # rollback-journal file it equally is (bytes 18-19, the format versions).
                raw = raw[:18] + b'\x01\x01' + raw[20:]
            conn = sqlite3.connect(':memory:')
            conn.deserialize(raw)
            return conn
        uri = 'file:' + quote(str(path.resolve()))
        wal = path.with_name(path.name + '-wal')
        uri += '?mode=ro' if wal.exists() else '?immutable=1'
        return sqlite3.connect(uri, uri=True)

    def _columns(self, table: str) -> list[str]:
        return [row[1] for row in self.conn.execute(f'PRAGMA table_info({table})')]

    def _read_tables(self) -> None:
        tables = {row[0] for row in self.conn.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not {'topics', 'messages'} <= tables:
            raise BagError(f'{self.path.name} is not rosbag2 sqlite3 storage (no topics or '
                           'messages table)')
        self.schema_version = 1
        if 'schema' in tables:
            row = self.conn.execute('SELECT max(schema_version) FROM schema').fetchone()
            self.schema_version = int(row[0] or 1)
        columns = self._columns('topics')
        qos_col = 'offered_qos_profiles' if 'offered_qos_profiles' in columns else "''"
        # id -> (name, type as stored, qos)
        self.topics: dict[int, tuple[str, str, list[QosSpec]]] = {}
        for tid, name, msgtype, qos in self.conn.execute(
                f'SELECT id, name, type, {qos_col} FROM topics'):
            try:
                profiles = parse_qos_profiles(qos)
            except ValueError:
                profiles = []
            self.topics[tid] = (name, msgtype, profiles)
        self.counts = dict.fromkeys(self.topics, 0)
        for tid, count in self.conn.execute(
                'SELECT topic_id, count(*) FROM messages GROUP BY topic_id'):
            if tid in self.counts:
                self.counts[tid] = count
        # Rows whose topic_id names no topic cannot be played; they are counted as lost.
        self.orphans = sum(count for tid, count in self.conn.execute(
            'SELECT topic_id, count(*) FROM messages GROUP BY topic_id')
            if tid not in self.topics)
        first, last = self.conn.execute(
            'SELECT min(timestamp), max(timestamp) FROM messages').fetchone()
        self.start_ns, self.end_ns = int(first or 0), int(last or 0)
        self.definitions: dict[str, Definition] = {}
        if 'message_definitions' in tables:
            for msgtype, encoding, text in self.conn.execute(
                    'SELECT topic_type, encoding, encoded_message_definition '
                    'FROM message_definitions'):
                self.definitions[msgtype] = Definition(msgtype, encoding, text)

    def messages(self, topic_ids: Sequence[int],
                 start_ns: int | None = None) -> Iterator[tuple[int, int, bytes]]:
        """Yield (timestamp, topic id, CDR bytes) in timestamp order."""
        if not topic_ids:
            return
        marks = ','.join('?' * len(topic_ids))
        query = f'SELECT timestamp, topic_id, data FROM messages WHERE topic_id IN ({marks})'
        args: list[int] = list(topic_ids)
        if start_ns is not None:
            query += ' AND timestamp >= ?'
            args.append(start_ns)
        query += ' ORDER BY timestamp, id'
        compressed = self.message_compression == 'message'
        try:
            for stamp, tid, data in self.conn.execute(query, args):
                yield stamp, tid, zstd_decompress(data) if compressed else bytes(data)
        except sqlite3.DatabaseError as err:
            raise BagError(f'sqlite3 storage is corrupt ({self.path.name}: {err})') from None

    def stored_type(self, tid: int) -> str:
        return normalize_type(self.topics[tid][1])

    def close(self) -> None:
        self.conn.close()
