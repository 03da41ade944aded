# SPDX-License-Identifier: Apache-2.0
"""Read a rosbag2 bag from its storage files, whatever metadata.yaml says.

`ros2 bag` trusts neither side alone and neither does this reader: the storage files
(sqlite3 through the stdlib, MCAP through the `mcap` package) are the truth for topics,
types and counts; metadata.yaml names the files and the compression, fills in what the
storage lacks (QoS in some versions) and is checked against the storage. Where they
disagree without loss, the reader says so in `notes`. Where messages are missing or
storage is damaged, it says so in `problems` with counts, and refuses the bag unless
`recover=True` asks for what can be salvaged.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
import heapq
from pathlib import Path

from rov_bag_tools.bagtypes import (
    BagError,
    Definition,
    Message,
    normalize_type,
    parse_qos_profiles,
    TopicInfo,
)
from rov_bag_tools.mcap_storage import McapFile, McapFormatError
from rov_bag_tools.metadata import BagMetadata, read_metadata
from rov_bag_tools.sqlite_storage import SqliteFile

STORAGE_SUFFIXES = ('.mcap', '.db3', '.db3.zstd')


@dataclass
class StorageFile:
    """One storage file of a bag, as bag_info lists it."""

    path: Path
    storage: str  # mcap or sqlite3
    size: int
    messages: int
    complete: bool = True  # mcap: the footer is there; sqlite3: always
    file_compression: str = ''


def storage_files(folder: Path) -> list[Path]:
    """Return the storage files in a folder (a bag without metadata.yaml)."""
    return sorted(p for p in folder.iterdir() if p.name.endswith(STORAGE_SUFFIXES))


def _storage_of(path: Path) -> str:
    return 'mcap' if path.name.endswith('.mcap') else 'sqlite3'


def _tail_cut_only(problems: Sequence[str]) -> bool:
    return bool(problems) and all('truncated' in p for p in problems)


class BagReader:
    """Open, verify and read a rosbag2 bag (folder, or a bare .mcap / .db3 file).

    Attributes after opening: topics (name -> TopicInfo with the storage's counts),
    start_ns, end_ns, storage, files, metadata (None without metadata.yaml), notes,
    problems, lost (topic -> messages promised but unreadable) and recovered (what was
    salvaged or how the bag was found, or None).
    """

    def __init__(self, path: str | Path, recover: bool = False) -> None:
        self.path = Path(path)
        self.recover = recover
        self.recovered: str | None = None
        self.metadata: BagMetadata | None = None
        self.topics: dict[str, TopicInfo] = {}
        self.stored_types: dict[str, str] = {}
        self.notes: list[str] = []
        self.problems: list[str] = []
        self.lost: dict[str, int] = {}
        self.definitions: dict[str, Definition] = {}
        self.files: list[StorageFile] = []
        self.start_ns = 0
        self.end_ns = 0
        self._sources: list[tuple[object, dict[str, list[int]]]] = []
        self._store = None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    # -- opening ----------------------------------------------------------------------------
    def _locate(self) -> list[Path]:
        if not self.path.exists():
            raise BagError(f'no bag at {self.path}: the path does not exist')
        if self.path.is_file():
            if not self.path.name.endswith(STORAGE_SUFFIXES):
                raise BagError(f'{self.path} is not a bag: want a folder, or a .mcap or '
                               '.db3 file')
            return [self.path]
        meta_path = self.path / 'metadata.yaml'
        if not meta_path.exists():
            files = storage_files(self.path)
            if not files:
                raise BagError(f'{self.path} is not a bag: no metadata.yaml and no .mcap or '
                               '.db3 storage file in it')
            self.recovered = (f'{self.path} has no metadata.yaml (recorder killed?): '
                              f'read {", ".join(f.name for f in files)} directly')
            return files
        self.metadata = meta = read_metadata(meta_path)
        files, missing = [], []
        for name in meta.files:
            # Early bags keep a folder prefix from where they were recorded (and rosbag2
            # itself uses the base name), so both are tried.
            for candidate in (self.path / name, self.path / Path(name).name):
                if candidate.is_file():
                    files.append(candidate)
                    break
            else:
                missing.append(name)
        if missing:
            raise BagError(f'Some storage files listed in {meta_path} are missing: {missing}')
        if not files:
            files = storage_files(self.path)
            if not files:
                raise BagError(f'{self.path}: metadata.yaml lists no storage file and none '
                               'is in the folder')
        return files

    def _open(self) -> None:
        files = self._locate()
        meta = self.metadata
        message_compression = ''
        if meta is not None and meta.compression_format:
            if meta.compression_format != 'zstd':
                raise BagError(f'{self.path}: compression {meta.compression_format!r} is not '
                               'supported (zstd is)')
            message_compression = meta.compression_mode
        for path in files:
            self._open_file(path, message_compression)
        self._check_against_metadata()
        spans = [(h.content.start_ns, h.content.end_ns) if isinstance(h, McapFile)
                 else (h.start_ns, h.end_ns)
                 for (h, _), f in zip(self._sources, self.files, strict=True) if f.messages]
        if spans:
            self.start_ns = min(s for s, _ in spans)
            self.end_ns = max(e for _, e in spans)
        self._decide()

    def _open_file(self, path: Path, message_compression: str) -> None:
        storage = _storage_of(path)
        ids: dict[str, list[int]] = {}
        try:
            if storage == 'mcap':
                handle = McapFile(path)
            else:
                handle = SqliteFile(path, message_compression)
        except McapFormatError as err:
            raise BagError(f'cannot read bag {self.path}: {err}') from None
        except OSError as err:
            raise BagError(f'cannot read {path}: {err}') from None
        self._sources.append((handle, ids))
        if isinstance(handle, McapFile):
            content = handle.content
            for cid, channel in content.channels.items():
                schema = content.schemas.get(channel.schema_id)
                msgtype = normalize_type(schema.name) if schema is not None else ''
                try:
                    qos = parse_qos_profiles(channel.metadata.get('offered_qos_profiles'))
                except ValueError:
                    qos = []
                self._add(channel.topic, msgtype, qos, content.counts.get(cid, 0))
                ids.setdefault(channel.topic, []).append(cid)
                if schema is not None and schema.name:
                    self.definitions.setdefault(msgtype, Definition(
                        msgtype, schema.encoding, schema.data.decode(errors='replace')))
            self.problems += [f'{path.name}: {p}' for p in content.problems]
            self.notes += [f'{path.name}: {n}' for n in content.notes]
            for cid, claimed in (content.claimed or {}).items():
                channel = content.channels.get(cid)
                got = content.counts.get(cid, 0)
                if channel is not None and claimed > got:
                    self.lost[channel.topic] = self.lost.get(channel.topic, 0) + claimed - got
                    if not content.problems:
                        self.problems.append(f'{path.name}: its summary counts {claimed} '
                                             f'messages on {channel.topic}, {got} were read')
            self.files.append(StorageFile(path, 'mcap', path.stat().st_size,
                                          content.message_count, content.complete))
        else:
            for tid, (name, msgtype, qos) in handle.topics.items():
                self._add(name, normalize_type(msgtype), qos, handle.counts.get(tid, 0))
                ids.setdefault(name, []).append(tid)
            self.definitions.update({normalize_type(k): v
                                     for k, v in handle.definitions.items()})
            if handle.orphans:
                self.problems.append(f'{path.name}: {handle.orphans} messages belong to no '
                                     'topic of the file')
            self.files.append(StorageFile(
                path, 'sqlite3', path.stat().st_size, sum(handle.counts.values()),
                file_compression='zstd' if path.name.endswith('.zstd') else ''))

    def _add(self, name: str, msgtype: str, qos: list, count: int) -> None:
        info = self.topics.get(name)
        if info is None:
            self.topics[name] = TopicInfo(name, msgtype, list(qos), count)
            self.stored_types[name] = msgtype
            return
        info.count += count
        if not info.qos:
            info.qos = list(qos)
        if not info.msgtype:
            info.msgtype = msgtype

    def _check_against_metadata(self) -> None:
        meta = self.metadata
        if meta is None:
            return
        for name, promised in meta.topics.items():
            info = self.topics.get(name)
            if info is None:
                if promised.count:
                    self.lost[name] = max(self.lost.get(name, 0), promised.count)
                    self.problems.append(f'{name} promises {promised.count}, storage holds 0 '
                                         '(the topic is not in the storage)')
                continue
            if not info.msgtype:
                info.msgtype = promised.msgtype
            elif promised.msgtype and promised.msgtype != info.msgtype:
                self.notes.append(f'{name}: metadata.yaml names the type {promised.msgtype}, '
                                  f'the storage {info.msgtype}; the storage is used')
            if not info.qos and promised.qos:
                info.qos = list(promised.qos)
                self.notes.append(f'{name}: QoS profiles from metadata.yaml (the storage '
                                  'has none)')
            if promised.count > info.count:
                self.lost[name] = max(self.lost.get(name, 0), promised.count - info.count)
                self.problems.append(f'{name} promises {promised.count}, storage holds '
                                     f'{info.count}')
            elif promised.count < info.count:
                self.notes.append(f'{name}: metadata.yaml counts {promised.count} messages, '
                                  f'the storage holds {info.count}')
        for name in self.topics:
            if name not in meta.topics:
                self.notes.append(f'{name} is in the storage but not in metadata.yaml')
        if meta.storage and meta.storage != self.storage:
            self.notes.append(f'metadata.yaml says storage {meta.storage!r}, the files are '
                              f'{self.storage}')

    def _decide(self) -> None:
        if not self.problems and not self.lost:
            return
        read = self.message_count
        lost = sum(self.lost.values())
        storage = [p for p in self.problems if ' promises ' not in p]
        detail = '; '.join(storage or self.problems)
        per_topic = ', '.join(f'{t} {n}' for t, n in sorted(self.lost.items()))
        if lost:
            lost_text = f'{read} of {read + lost} messages readable, {lost} lost ({per_topic})'
        else:
            lost_text = f'{read} messages readable, ' + (
                'none lost' if self.metadata else 'the loss is not known (no metadata.yaml)')
        killed = self.metadata is None and self.path.is_dir() and _tail_cut_only(self.problems)
        if not self.recover and not killed:
            hint = (f'; pass --recover to play the {read} readable messages' if read
                    else '; nothing in it can be read')
            if not storage:
                raise BagError(f'bag {self.path}: metadata.yaml promises messages that are '
                               f'absent from the storage ({detail}){hint}')
            raise BagError(f'bag {self.path}: storage is truncated or damaged: {detail}; '
                           f'{lost_text}{hint}')
        if read == 0:
            raise BagError(f'bag {self.path}: nothing could be salvaged: {detail}; {lost_text}')
        note = f'salvaged {read} complete messages ({detail}); {lost_text}'
        self.recovered = f'{self.recovered}; {note}' if self.recovered else note

    # -- what it holds ------------------------------------------------------------------------
    @property
    def storage(self) -> str:
        kinds = {f.storage for f in self.files}
        return kinds.pop() if len(kinds) == 1 else '+'.join(sorted(kinds))

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns)

    @property
    def compression(self) -> str:
        """In words: none, zstd file or zstd message (and MCAP chunk compression)."""
        meta = self.metadata
        if meta is not None and meta.compression_format:
            return f'{meta.compression_format} {meta.compression_mode or "file"}'
        if any(f.file_compression for f in self.files):
            return 'zstd file'
        return 'none'

    def typestore(self):
        """Return (rosbags typestore with the bag's own definitions, {type: why not})."""
        if self._store is None:
            from rov_bag_tools.typedefs import bag_typestore
            definitions = dict(self.definitions)
            for info in self.topics.values():
                kind = info.msgtype
                if kind in definitions or not kind:
                    continue
                base = kind.rsplit('_', 1)[0]
                if kind.endswith(('_Event', '_Request', '_Response')) and base in definitions:
                    # rosbag2 keeps a service's definition under the service's own name.
                    source = definitions[base]
                    definitions[kind] = Definition(kind, source.encoding, source.text)
                else:
                    definitions[kind] = Definition(kind, '', '')
            store, why = bag_typestore(definitions.values())
            for info in self.topics.values():
                if info.msgtype not in store.fielddefs and info.msgtype not in why:
                    why[info.msgtype] = 'not decodable'
            self._store = (store, why)
        return self._store

    def decode(self, msg: Message):
        """Deserialize a message with the Jazzy types or the bag's own definitions."""
        store, _ = self.typestore()
        return store.deserialize_cdr(msg.data, msg.msgtype)

    # -- reading ------------------------------------------------------------------------------
    def messages(self, topics: Sequence[str] | None = None,
                 start_ns: int | None = None) -> Iterator[Message]:
        """Yield messages in timestamp order, optionally only some topics, from start_ns."""
        wanted = set(self.topics if topics is None else topics)
        streams = []
        for index, (handle, ids) in enumerate(self._sources):
            names = {cid: name for name, cids in ids.items() if name in wanted
                     for cid in cids}
            if names:
                streams.append(self._file_messages(index, handle, names, start_ns))
        try:
            for _, _, msg in heapq.merge(*streams, key=lambda item: item[:2]):
                yield msg
        except (OSError, ValueError) as err:
            raise BagError(f'bag {self.path} is corrupt while reading: {err}') from None

    def _file_messages(self, index: int, handle, names: dict[int, str],
                       start_ns: int | None) -> Iterator[tuple[int, int, Message]]:
        types = {cid: self.topics[name].msgtype for cid, name in names.items()}
        try:
            for stamp, cid, data in handle.messages(list(names), start_ns):
                yield stamp, index, Message(names[cid], types[cid], stamp, data)
        except McapFormatError as err:
            raise BagError(f'bag {self.path}: {err}') from None

    def close(self) -> None:
        for handle, _ in self._sources:
            handle.close()
        self._sources = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
