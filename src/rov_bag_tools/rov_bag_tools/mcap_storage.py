# SPDX-License-Identifier: Apache-2.0
"""Read, verify and salvage MCAP storage files with the `mcap` package.

Opening a file reads every record once, top level by top level, verifies each chunk and
counts the messages per channel: those are the counts of the storage, compared
with what the summary section and metadata.yaml claim. A clean, finished file is then
played chunk by chunk through the summary's chunk index, in log-time order. A file that is
cut or damaged keeps what could be read:
- a record cut by the end of the file: a cut chunk is decompressed as far as its bytes
  go, and its whole messages are kept (they cannot be CRC-checked);
- a chunk that does not decompress, fails its CRC, or whose records disagree with its
  size, its time range or the message index after it is dropped whole (writers may
  leave the CRC at 0, and zstd then turns overwritten bytes into garbage silently);
- bytes that are not a record (e.g. overwritten): reading resumes at the next chunk,
  found through the summary's chunk index or, without one, by looking for a chunk
  record that parses and passes its CRC.
Every such loss is described in `problems`.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
import heapq
from io import BytesIO
import mmap
from pathlib import Path
import struct
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema, Statistics
from mcap.stream_reader import breakup_chunk, StreamReader

MAGIC = b'\x89MCAP0\r\n'
_OPCODES = {int(op) for op in Opcode}
_COMPRESSIONS = {'', 'zstd', 'lz4'}
_CHUNK_FIXED = 8 + 8 + 8 + 4  # start, end, uncompressed size, crc (then the strings)


@dataclass
class McapContent:
    """What one MCAP file holds and what could not be read."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    claimed: dict[int, int] | None = None  # the summary's Statistics, where readable
    complete: bool = False  # the footer was reached: the writer finished the file
    problems: list[str] = field(default_factory=list)
    # Damage past the data section (summary, footer): no message is lost by it.
    notes: list[str] = field(default_factory=list)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def _lz4():
    """Return the lz4.frame module the mcap package decodes lz4 chunks with."""
    from mcap import stream_reader
    if stream_reader.lz4 is None:
        raise McapError('lz4 chunks need the lz4 package')
    return stream_reader.lz4


def _read_record(data: bytes | memoryview, at: int):
    """Parse the record at `at` with mcap's record classes; returns (record, next offset)."""
    length = struct.unpack_from('<Q', data, at + 1)[0]
    end = at + 9 + length
    stream = StreamReader(BytesIO(bytes(data[at:end])), skip_magic=True, emit_chunks=True,
                          record_size_limit=None)
    for record in stream.records:
        return record, end
    return None, end  # a record type this reader skips (opcode known, body ignored)


def _cut_chunk_records(body: bytes) -> list:
    """Whole records from the start of a chunk whose end was cut off."""
    if len(body) < _CHUNK_FIXED + 4:
        return []
    size = struct.unpack_from('<I', body, _CHUNK_FIXED)[0]
    at = _CHUNK_FIXED + 4
    compression = bytes(body[at:at + size]).decode(errors='replace')
    data = bytes(body[at + size + 8:])
    try:
        if compression == 'zstd':
            import zstandard
            data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        elif compression == 'lz4':
            data = _lz4().LZ4FrameDecompressor().decompress(data)
        elif compression:
            return []
    except Exception:  # noqa: BLE001 - a cut frame may still fail early; keep nothing
        return []
    records = []
    stream = ReadDataStream(BytesIO(data))
    at = 0
    while at + 9 <= len(data):
        opcode = data[at]
        length = struct.unpack_from('<Q', data, at + 1)[0]
        if at + 9 + length > len(data):
            break
        stream = ReadDataStream(BytesIO(data[at + 9:at + 9 + length]))
        try:
            if opcode == Opcode.MESSAGE:
                records.append(Message.read(stream, length))
            elif opcode == Opcode.CHANNEL:
                records.append(Channel.read(stream))
            elif opcode == Opcode.SCHEMA:
                records.append(Schema.read(stream))
        except (McapError, struct.error, UnicodeDecodeError, ValueError):
            break
        at += 9 + length
    return records


def _looks_like_chunk(data: bytes, at: int) -> bool:
    """Whether a chunk record that parses and passes its CRC starts at `at`."""
    if at + 9 + _CHUNK_FIXED + 4 > len(data) or data[at] != Opcode.CHUNK:
        return False
    length = struct.unpack_from('<Q', data, at + 1)[0]
    body = at + 9
    if body + length > len(data):
        return False
    size = struct.unpack_from('<I', data, body + _CHUNK_FIXED)[0]
    if size > 8 or body + _CHUNK_FIXED + 4 + size + 8 > len(data):
        return False
    compression = data[body + _CHUNK_FIXED + 4:body + _CHUNK_FIXED + 4 + size]
    if compression.decode(errors='replace') not in _COMPRESSIONS:
        return False
    inner = struct.unpack_from('<Q', data, body + _CHUNK_FIXED + 4 + size)[0]
    if _CHUNK_FIXED + 4 + size + 8 + inner != length:
        return False
    try:
        chunk, _ = _read_record(data, at)
        breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001 - any failure means: not a chunk here
        return False
    return chunk.uncompressed_crc != 0


def _indexed_count(indexes: Sequence) -> str:
    if not indexes or any(index is None for index in indexes):
        return 'unknown number of'
    return str(sum(len(index.records) for index in indexes))


def _inspect_chunk(chunk: Chunk, indexes: Sequence) -> tuple[str, list, list]:
    """Return (why the chunk cannot be trusted or '', its messages, its declarations).

    Messages are (channel id, log time, offset); declarations the Schema and Channel
    records.

    Writers may leave the CRC at 0 (rosbags does), and zstd then decodes overwritten
    bytes into garbage of the right length without an error. So beyond the CRC, every
    record must parse, end exactly at the chunk's end, lie within the chunk's time range
    and match the message index that follows the chunk, offset for offset.
    """
    try:
        if chunk.compression == 'zstd':
            import zstandard
            raw = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == 'lz4':
            raw = _lz4().decompress(chunk.data)
        elif chunk.compression:
            return f'unknown compression {chunk.compression!r}', [], []
        else:
            raw = chunk.data
    except Exception as err:  # noqa: BLE001 - the codecs raise their own error types
        return f'{chunk.compression} data does not decompress: {err}', [], []
    why, found, declared = _check_records(chunk, raw)
    if why:
        return why, [], []
    if any(index is None for index in indexes):
        return 'its message index is damaged', [], []
    if indexes:
        indexed = {(index.channel_id, stamp, offset)
                   for index in indexes for stamp, offset in index.records}
        if indexed != set(found):
            return (f'{len(indexed ^ set(found))} messages disagree with its message index',
                    [], [])
    return '', found, declared


def _check_records(chunk: Chunk, raw: bytes) -> tuple[str, list, list]:
    if len(raw) != chunk.uncompressed_size:
        return f'{len(raw)} bytes where {chunk.uncompressed_size} were written', [], []
    if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
        return 'CRC mismatch', [], []
    found, declared, at = [], [], 0
    while at < len(raw):
        if at + 9 > len(raw):
            return f'a record header cut at byte {at}', [], []
        opcode = raw[at]
        length = struct.unpack_from('<Q', raw, at + 1)[0]
        if at + 9 + length > len(raw):
            return f'a record at byte {at} runs past the chunk end', [], []
        if opcode == Opcode.MESSAGE:
            if length < 22:
                return f'a message record at byte {at} is too short', [], []
            channel, _, log_time = struct.unpack_from('<HIQ', raw, at + 9)
            if not chunk.message_start_time <= log_time <= chunk.message_end_time:
                return (f'a message at byte {at} is stamped outside the chunk time range',
                        [], [])
            found.append((channel, log_time, at))
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            try:
                declared.append(_read_record(raw, at)[0])
            except Exception:  # noqa: BLE001 - any parse failure damages the chunk
                return f'a damaged declaration record at byte {at}', [], []
        else:
            return f'an unexpected record (opcode {opcode:#04x}) at byte {at}', [], []
        at += 9 + length
    return '', found, declared


class McapFile:
    """One MCAP file: verified on opening, then read in log-time order."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.content = McapContent()
        # Where salvaging: the offsets of the good chunks, and the messages read outside
        # of them (top-level messages, the whole ones of a cut chunk).
        self._good_chunks: list[int] = []
        self._loose: list[Message] = []
        self._salvaged: list[Message] | None = None
        self._summary = None
        self._times: list[int] = []
        with path.open('rb') as stream:
            if stream.read(8) != MAGIC:
                raise McapFormatError('not an mcap file or corrupt header (File magic is '
                                      'invalid.)')
            stream.seek(0)
            # Mapped, not read: a bag can be larger than the memory.
            with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
                self._read_summary()
                self._scan(data)
        if self._times:
            self.content.start_ns, self.content.end_ns = min(self._times), max(self._times)

    # -- verification -----------------------------------------------------------------------
    def _read_summary(self) -> None:
        try:
            with self.path.open('rb') as stream:
                summary = SeekingReader(stream, record_size_limit=2**32).get_summary()
        except Exception:  # noqa: BLE001 - no footer, or a damaged summary: none to use
            return
        if summary is not None and summary.statistics is not None:
            self._summary = summary
            self.content.claimed = dict(summary.statistics.channel_message_counts)
            # Channels are known even where the chunk that first declared them is lost.
            self.content.schemas.update(summary.schemas)
            self.content.channels.update(summary.channels)
            self.content.counts.update(dict.fromkeys(summary.channels, 0))

    def _keep(self, records: Sequence, loose: bool) -> int:
        kept = 0
        for record in records:
            if isinstance(record, Schema):
                self.content.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                self.content.channels.setdefault(record.id, record)
                self.content.counts.setdefault(record.id, 0)
            elif isinstance(record, Message) and self._count(record.channel_id,
                                                              record.log_time):
                if loose:
                    self._loose.append(record)
                kept += 1
        return kept

    def _count(self, channel: int, log_time: int) -> bool:
        if channel not in self.content.channels:
            return False
        self.content.counts[channel] += 1
        if not self._times:
            self._times = [log_time, log_time]
        elif log_time < self._times[0]:
            self._times[0] = log_time
        elif log_time > self._times[1]:
            self._times[1] = log_time
        return True

    def _scan(self, data: bytes) -> None:
        content = self.content
        at, end = 8, len(data)
        data_end = False
        chunk_offsets = sorted(ci.chunk_start_offset
                               for ci in (self._summary.chunk_indexes if self._summary
                                          else []))
        while at < end:
            if end - at < 9:
                content.problems.append(
                    f'truncated: the last {end - at} bytes are a cut record header')
                break
            opcode = data[at]
            length = struct.unpack_from('<Q', data, at + 1)[0]
            if opcode in _OPCODES and at + 9 + length > end:
                if opcode == Opcode.CHUNK:
                    got = self._keep(_cut_chunk_records(data[at + 9:]), True)
                    content.problems.append(
                        f'truncated inside a chunk at offset {at}: kept its first '
                        f'{got} whole messages (not CRC-checked)')
                else:
                    content.problems.append(f'truncated inside a record at offset {at}')
                break
            record = None
            if opcode in _OPCODES:
                try:
                    record, _ = _read_record(data, at)
                except Exception:  # noqa: BLE001 - a damaged record: resynchronise below
                    record = False
            if (opcode not in _OPCODES or record is False) and data_end:
                content.notes.append(f'the summary section is damaged at offset {at}; every '
                                     'message was read from the data section before it')
                break
            if opcode not in _OPCODES or record is False:
                resume = self._resync(data, at, chunk_offsets)
                content.problems.append(
                    f'{(resume or end) - at} bytes at offset {at} are not mcap records '
                    f'(overwritten?); ' + (f'reading resumed at the chunk at {resume}'
                                           if resume else 'no chunk after them'))
                if resume is None:
                    break
                at = resume
                continue
            if isinstance(record, Chunk):
                start = at
                at += 9 + length
                # The message index records that follow a chunk are part of its check.
                indexes = []
                while at + 9 <= end and data[at] == Opcode.MESSAGE_INDEX:
                    size = struct.unpack_from('<Q', data, at + 1)[0]
                    if at + 9 + size > end:
                        break
                    try:
                        indexes.append(_read_record(data, at)[0])
                    except Exception:  # noqa: BLE001 - a damaged index damages the chunk
                        indexes.append(None)
                    at += 9 + size
                why, found, declared = _inspect_chunk(record, indexes)
                if why:
                    content.problems.append(
                        f'the chunk at offset {start} is damaged ({why}): its '
                        f'{_indexed_count(indexes)} messages are dropped')
                else:
                    self._keep(declared, False)
                    for channel, log_time, _ in found:
                        self._count(channel, log_time)
                    self._good_chunks.append(start)
                continue
            elif isinstance(record, DataEnd):
                data_end = True
            elif isinstance(record, Footer):
                content.complete = True
                break
            elif isinstance(record, Statistics) and content.claimed is None:
                content.claimed = dict(record.channel_message_counts)
            elif isinstance(record, (Schema, Channel, Message)):
                self._keep([record], True)
            at += 9 + length
        # The seeking reader serves a finished, undamaged file that is wholly chunked.
        self.salvaging = bool(content.problems or self._loose) or self._summary is None or (
            len(self._good_chunks) != len(self._summary.chunk_indexes))

    @staticmethod
    def _resync(data: bytes, at: int, chunk_offsets: Sequence[int]) -> int | None:
        for offset in chunk_offsets:
            if offset > at and _looks_like_chunk(data, offset):
                return offset
        probe = data.find(b'\x06', at + 1)
        while probe != -1:
            if _looks_like_chunk(data, probe):
                return probe
            probe = data.find(b'\x06', probe + 1)
        return None

    # -- reading ------------------------------------------------------------------------------
    def _salvage(self) -> list[Message]:
        """Every readable message of a damaged or unfinished file, in log-time order."""
        if self._salvaged is None:
            messages = list(self._loose)
            with self.path.open('rb') as stream, mmap.mmap(
                    stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
                for offset in self._good_chunks:
                    chunk, _ = _read_record(data, offset)
                    messages += [r for r in breakup_chunk(chunk, validate_crc=True)
                                 if isinstance(r, Message)
                                 and r.channel_id in self.content.channels]
            messages.sort(key=lambda m: m.log_time)
            self._salvaged = messages
        return self._salvaged

    def messages(self, channel_ids: Sequence[int],
                 start_ns: int | None = None) -> Iterator[tuple[int, int, bytes]]:
        """Yield (log time, channel id, CDR bytes) in log-time order."""
        wanted = set(channel_ids)
        if not wanted:
            return
        if self.salvaging:
            for msg in self._salvage():
                if msg.channel_id in wanted and (start_ns is None or msg.log_time >= start_ns):
                    yield msg.log_time, msg.channel_id, msg.data
            return
        # Chunk by chunk through the summary's chunk index (mcap's own reader orders
        # every message through a priority queue, which costs 3 times the reading):
        # chunks that do not overlap in time are played one after the other, each sorted;
        # overlapping ones are merged.
        chunks = sorted((c for c in self._summary.chunk_indexes
                         if start_ns is None or c.message_end_time >= start_ns),
                        key=lambda c: (c.message_start_time, c.chunk_start_offset))
        try:
            with self.path.open('rb') as stream, mmap.mmap(
                    stream.fileno(), 0, access=mmap.ACCESS_READ) as data:
                def read(index) -> list[tuple[int, int, bytes]]:
                    chunk, _ = _read_record(data, index.chunk_start_offset)
                    found = [(r.log_time, r.channel_id, r.data) for r in breakup_chunk(
                        chunk, validate_crc=True) if isinstance(r, Message)
                        and r.channel_id in wanted
                        and (start_ns is None or r.log_time >= start_ns)]
                    found.sort(key=lambda item: item[0])
                    return found

                if all(b.message_start_time >= a.message_end_time
                       for a, b in zip(chunks, chunks[1:])):
                    for index in chunks:
                        yield from read(index)
                    return
                heap: list = []
                order = 0
                for index in chunks:
                    while heap and heap[0][0] < index.message_start_time:
                        item = heapq.heappop(heap)
                        yield item[0], item[2], item[3]
                    for stamp, channel, payload in read(index):
                        heapq.heappush(heap, (stamp, order, channel, payload))
                        order += 1
                while heap:
                    item = heapq.heappop(heap)
                    yield item[0], item[2], item[3]
        except (McapError, zlib.error, ValueError, struct.error) as err:
            raise McapFormatError(f'{self.path.name} changed or broke while being read '
                                  f'({err})') from None

    def close(self) -> None:
        self._loose = []
        self._salvaged = None


class McapFormatError(Exception):
    """An MCAP file that cannot be read at all."""
