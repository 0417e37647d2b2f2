"""Just enough MCAP to index a file fast, and to say what is wrong with a damaged one.

`McapFile.parse(data)` reads a file held in memory (bytes, or a view of a reused buffer).
A complete file is read through its footer and summary, after checking the summary and
data-section CRCs; a file cut short
is read record by record up to its last complete record (what `NonSeekingReader`
yields before it raises at the torn tail). Chunks are decompressed and CRC-checked on
demand, and the messages of a channel in a chunk come out as arrays of log times and
payload offsets, from the chunk's message index when there is one: no message is
parsed unless the caller asks for it. `messages` does it for a whole file at once: every
chunk decompressed into one buffer, every wanted channel's message indexes checked in one
go. Schema, channel, statistics, chunk index and metadata records are read by the mcap
library's record classes (`mcap.records`); chunks,
message indexes, the footer and the data end by `struct` and numpy, in place: a chunk is
not copied, a message index is one array.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Metadata, MetadataIndex, Schema, Statistics
from numpy.typing import NDArray

from knotlog.schemas.decode import unaligned
from knotlog.schemas.mcapio.damage import DamagedFileError
from knotlog.schemas.mcapio.inflate import Budget, decompress
from knotlog.schemas.mcapio.spans import (
    MESSAGE_HEADER,
    NO_SPANS,
    OP_CHANNEL,
    OP_MESSAGE,
    OP_SCHEMA,
    Spans,
    indexed,
    log_times,
    walk,
)

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
_DATA_END_SIZE = 1 + 8 + 4
OP_FOOTER, OP_CHUNK, OP_MESSAGE_INDEX = Opcode.FOOTER, Opcode.CHUNK, Opcode.MESSAGE_INDEX
OP_CHUNK_INDEX, OP_STATISTICS = Opcode.CHUNK_INDEX, Opcode.STATISTICS
OP_METADATA, OP_METADATA_INDEX, OP_DATA_END = (
    Opcode.METADATA,
    Opcode.METADATA_INDEX,
    Opcode.DATA_END,
)


@dataclass(frozen=True)
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str


@dataclass
class ChunkRef:
    offset: int  # of the chunk record's content in the file
    message_indexes: dict[int, int] | None  # channel id -> offset of its MessageIndex record
    records: bytes | None = None  # decompressed, when read while parsing the file
    walked: dict[int, Spans] | None = None  # every channel's messages, when walked


@dataclass(frozen=True)
class Messages:
    """A file's chunks, decompressed end to end, and some channels' messages in them."""

    data: bytes
    spans: dict[int, Spans]  # channel id -> its messages' log times and payload offsets
    counts: dict[int, int]  # channel id -> messages (every channel's)


Data = bytes | memoryview  # a file's content


@dataclass
class McapFile:
    data: Data
    complete: bool  # False: cut short, read up to its last complete record
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    statistics: Statistics | None = None
    loose_messages: int = 0  # outside chunks, seen (without a summary): not read
    _schemas: dict[int, tuple[str, str]] = field(default_factory=dict)  # id: name, encoding
    _decompressor: zstandard.ZstdDecompressor = field(default_factory=zstandard.ZstdDecompressor)
    _budget: Budget = field(init=False)  # what its chunks may still inflate to

    def __post_init__(self) -> None:
        self._budget = Budget.of(len(self.data))

    @staticmethod
    def parse(data: Data) -> McapFile:
        if not data:
            raise DamagedFileError("empty", "empty file")
        if data[: len(MAGIC)] != MAGIC:
            raise DamagedFileError("not_mcap", "not an MCAP file (no MCAP magic at the start)")
        try:
            if len(data) >= 2 * len(MAGIC) + _FOOTER_SIZE and data[-len(MAGIC) :] == MAGIC:
                return _parse_complete(data)
            return _parse_stream(data, complete=False)
        except DamagedFileError:
            raise
        except Exception as e:
            why = f"unparsable MCAP records ({type(e).__name__}: {e})"
            raise DamagedFileError("corrupt", why) from e

    # -- building, while parsing ------------------------------------------------------

    def _record(self, op: int, start: int, end: int, data: bytes | None = None) -> None:
        buffer = self.data if data is None else data
        if op == OP_SCHEMA:
            schema = _read(Schema, buffer, start, end)
            self._schemas[schema.id] = (schema.name, schema.encoding)
        elif op == OP_CHANNEL:
            channel = _read(Channel, buffer, start, end)
            name, schema_encoding = self._schemas.get(channel.schema_id, ("", ""))
            self.channels[channel.id] = ChannelInfo(
                channel.id, channel.topic, channel.message_encoding, name, schema_encoding
            )
        elif op == OP_STATISTICS:
            self.statistics = _read(Statistics, buffer, start, end)
        elif op == OP_CHUNK_INDEX:
            index = _read(ChunkIndex, buffer, start, end)
            chunk_start = index.chunk_start_offset
            if chunk_start + 9 + _CHUNK_HEAD > len(self.data) or self.data[chunk_start] != OP_CHUNK:
                why = f"a chunk index points at byte {chunk_start}, not at a chunk"
                raise DamagedFileError("corrupt", why)
            offsets = index.message_index_offsets or None  # None: no index, walk the chunk
            self.chunks.append(ChunkRef(chunk_start + 9, offsets))
        elif op == OP_METADATA:
            metadata = _read(Metadata, buffer, start, end)
            self.metadata.setdefault(metadata.name, dict(metadata.metadata))
        elif op == OP_METADATA_INDEX:
            entry = _read(MetadataIndex, buffer, start, end)
            op_found, length = struct.unpack_from("<BQ", self.data, entry.offset)
            if op_found != OP_METADATA:
                raise DamagedFileError("corrupt", f"metadata index points at record {op_found:#x}")
            self._record(OP_METADATA, entry.offset + 9, entry.offset + 9 + length)
        elif op == OP_CHUNK:
            self.chunks.append(ChunkRef(start, None))

    # -- chunks -----------------------------------------------------------------------

    def read_chunk(self, ref: ChunkRef) -> bytes:
        """The chunk's records, decompressed, after checking its CRC."""
        if ref.records is not None:
            return ref.records
        _, _, size, crc, name_len = struct.unpack_from("<QQQII", self.data, ref.offset)
        at = ref.offset + 32
        compression = str(self.data[at : at + name_len], "utf-8")
        (length,) = struct.unpack_from("<Q", self.data, at + name_len)
        at += name_len + 8
        raw = memoryview(self.data)[at : at + length]  # a view: no copy
        where = f"chunk at byte {ref.offset}"
        self._budget.spend(size, where)
        records = decompress(compression, raw, size, where=where, decompressor=self._decompressor)
        if crc and zlib.crc32(records) != crc:
            raise DamagedFileError("crc", f"CRC mismatch in the chunk at byte {ref.offset}")
        return records

    def spans(self, ref: ChunkRef, records: bytes, channel_ids: set[int]) -> dict[int, Spans]:
        """The messages of these channels in a chunk (every channel's when the chunk has no
        message index: the chunk is walked record by record then)."""
        if ref.walked is not None:
            return ref.walked
        if ref.message_indexes is None:
            return walk(records)
        found: dict[int, Spans] = {}
        for channel_id in channel_ids:
            offset = ref.message_indexes.get(channel_id)
            if offset is None:
                found[channel_id] = NO_SPANS
                continue
            found[channel_id] = indexed(records, self._message_index(offset, channel_id))
        return found

    def _message_index(self, offset: int, channel_id: int) -> NDArray[np.uint64]:
        """The (log time, offset) pairs of the channel's message index record at `offset`."""
        if offset + 15 <= len(self.data):
            op, _, found_id, size = struct.unpack_from("<BQHI", self.data, offset)
            if (
                op == OP_MESSAGE_INDEX
                and found_id == channel_id
                and size % 16 == 0
                and offset + 15 + size <= len(self.data)
            ):
                pairs = np.frombuffer(self.data, "<u8", size // 8, offset + 15)
                return pairs.reshape(-1, 2)
        raise DamagedFileError("corrupt", f"bad message index at byte {offset}")

    def messages(self, channel_ids: set[int]) -> Messages:
        """Every chunk read (decompressed, CRC-checked) into one buffer, and where the
        messages of these channels lie in it, in file order (chunk by chunk, each chunk's
        in its message index's order); with every channel's message count."""
        buffers = [self.read_chunk(ref) for ref in self.chunks]
        bases = np.cumsum([0] + [len(b) for b in buffers[:-1]]).tolist() if buffers else []
        joined = b"".join(buffers)
        chunks = [
            (ref, base, base + len(records))
            for ref, records, base in zip(self.chunks, buffers, bases, strict=True)
        ]
        wanted = sorted(channel_ids)
        counts: dict[int, int] = {}
        spans: dict[int, list[Spans]] = {c: [] for c in wanted}
        if not chunks:
            groups = []
        elif all(ref.walked is None and ref.message_indexes is not None for ref in self.chunks):
            groups = [list(range(len(chunks)))]  # the common case: all message indexes at once
        else:
            groups = [[i] for i in range(len(chunks))]  # chunk by chunk, in order
        for group in groups:
            ref, base, _ = chunks[group[0]]
            if ref.walked is not None or ref.message_indexes is None:
                walked = ref.walked if ref.walked is not None else walk(buffers[group[0]])
                for channel_id, found in walked.items():
                    counts[channel_id] = counts.get(channel_id, 0) + len(found.times)
                    if channel_id in spans:
                        spans[channel_id].append(found.shifted(base))
                continue
            for channel_id, found in self._indexed(
                joined, [chunks[i] for i in group], wanted
            ).items():
                counts[channel_id] = counts.get(channel_id, 0) + len(found.times)
                spans[channel_id].append(found)
        return Messages(joined, {c: _concatenate(parts) for c, parts in spans.items()}, counts)

    def _indexed(
        self, joined: bytes, chunks: list[tuple[ChunkRef, int, int]], wanted: list[int]
    ) -> dict[int, Spans]:
        """The messages of the `wanted` channels in these chunks (each with its [start, end)
        in `joined`), from their message indexes: channel by channel, chunk by chunk."""
        blocks: list[NDArray[np.int64]] = []  # rows: log time, offset, chunk start, chunk end
        sizes: list[int] = []  # messages per wanted channel
        for channel_id in wanted:
            size_before = sum(len(b) for b in blocks)
            for ref, start, end in chunks:
                assert ref.message_indexes is not None
                offset = ref.message_indexes.get(channel_id)
                if offset is None:
                    continue
                pairs = self._message_index(offset, channel_id)
                block = np.empty((len(pairs), 4), np.int64)
                block[:, 0] = log_times(pairs[:, 0])
                block[:, 1] = pairs[:, 1]
                block[:, 1] += start
                block[:, 2], block[:, 3] = start, end
                blocks.append(block)
            sizes.append(sum(len(b) for b in blocks) - size_before)
        if not blocks:
            return {}
        found = _check_messages(joined, np.concatenate(blocks))
        bounds = np.cumsum([0, *sizes]).tolist()
        return {
            channel_id: Spans(found.times[a:b], found.starts[a:b], found.ends[a:b])
            for channel_id, a, b in zip(wanted, bounds[:-1], bounds[1:], strict=True)
            if b > a
        }


def _parse_complete(data: Data) -> McapFile:
    footer_at = len(data) - len(MAGIC) - _FOOTER_SIZE
    op, length, summary_start, summary_offsets, summary_crc = struct.unpack_from(
        "<BQQQI", data, footer_at
    )
    if op != OP_FOOTER or length != _FOOTER_SIZE - 9:
        return _parse_stream(data, complete=False)  # no footer: torn inside the summary
    data_end_at = (summary_start or footer_at) - _DATA_END_SIZE
    op, length, data_crc = struct.unpack_from("<BQI", data, data_end_at)
    if op != OP_DATA_END or length != _DATA_END_SIZE - 9:  # neither is under a CRC
        raise DamagedFileError("corrupt", "no data end record before the summary")
    view = memoryview(data)  # slices of a view copy nothing
    if data_crc and zlib.crc32(view[:data_end_at]) != data_crc:
        raise DamagedFileError("crc", "CRC mismatch in the data section")
    if summary_crc and zlib.crc32(view[summary_start : footer_at + 25]) != summary_crc:
        raise DamagedFileError("crc", "CRC mismatch in the summary section")
    if not summary_start:
        return _parse_stream(data, complete=True)
    file = McapFile(data, complete=True)
    summary_end = summary_offsets or footer_at
    for op, start, end in _records(data, summary_start, summary_end):
        file._record(op, start, end)
    if not file.chunks:  # no chunk index to find them by: read the data section
        return _parse_stream(data, complete=True)
    return file


def _parse_stream(data: Data, *, complete: bool) -> McapFile:
    """Record by record, without the summary: chunks are read as they come, since the
    channels (and schemas) may be defined only inside them."""
    file = McapFile(data, complete=complete)
    for op, start, end in _records(data, len(MAGIC), len(data)):
        if op in (OP_DATA_END, OP_FOOTER):
            break
        file._record(op, start, end)
        file.loose_messages += op == OP_MESSAGE
        if op == OP_CHUNK:
            ref = file.chunks[-1]
            ref.records = file.read_chunk(ref)
            ref.walked = walk(ref.records, file._record)
    return file


def _records(data: Data, start: int, end: int) -> list[tuple[int, int, int]]:
    """(opcode, content start, content end) of the complete records in [start, end)."""
    out, at = [], start
    while at + 9 <= end:
        op, length = struct.unpack_from("<BQ", data, at)
        if at + 9 + length > end:
            break
        out.append((op, at + 9, at + 9 + length))
        at += 9 + length
    return out


_CHUNK_HEAD = 8 + 8 + 8 + 4 + 4 + 8  # a chunk's content up to its records, compression ""
_Record = TypeVar("_Record", Schema, Channel, Statistics, ChunkIndex, Metadata, MetadataIndex)


def _read(kind: type[_Record], data: Data, start: int, end: int) -> _Record:
    """The record of this kind whose content is [start, end) of `data`, read by the mcap
    library's record class. A field running past the record's end is a short read, then
    a struct.error or EndOfFile at the next field; a short read as the last field is one
    knotlog does not use (a schema's data, a metadata index's name)."""
    try:
        record: _Record = kind.read(ReadDataStream(io.BytesIO(data[start:end])))
    except (struct.error, EndOfFile) as e:
        raise DamagedFileError("corrupt", "a record's field runs past the record's end") from e
    return record


def _check_messages(data: bytes, rows: NDArray[np.int64]) -> Spans:
    """The messages that message-index entries point at (rows: log time, offset, and
    [start, end) of the chunk the offset is in), checked."""
    offsets, chunk_ends = rows[:, 1], rows[:, 3]
    array = np.frombuffer(data, np.uint8)
    if (offsets + MESSAGE_HEADER > chunk_ends).any() or (offsets < rows[:, 2]).any():
        raise DamagedFileError("corrupt", "message index points outside its chunk")
    if not (array[offsets] == OP_MESSAGE).all():
        raise DamagedFileError("corrupt", "message index does not point at messages")
    lengths = unaligned(array, "<u8")[offsets + 1].astype(np.int64)
    ends = offsets + 9 + lengths
    if (ends > chunk_ends).any() or (lengths < MESSAGE_HEADER - 9).any():
        raise DamagedFileError("corrupt", "a message runs past the end of its chunk")
    return Spans(rows[:, 0], offsets + MESSAGE_HEADER, ends)


def _concatenate(parts: list[Spans]) -> Spans:
    if len(parts) == 1:
        return parts[0]
    if not parts:
        return NO_SPANS
    columns = zip(*((p.times, p.starts, p.ends) for p in parts), strict=True)
    return Spans(*(np.concatenate(c) for c in columns))
