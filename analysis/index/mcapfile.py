"""Just enough MCAP to index a file fast, and to say what is wrong with a damaged one.

`McapFile.parse(data)` reads a file held in memory. A complete file is read through its
footer and summary, after checking the summary and data-section CRCs; a file cut short
is read record by record up to its last complete record (what `NonSeekingReader`
yields before it raises at the torn tail). Chunks are decompressed and CRC-checked on
demand, and the messages of a channel in a chunk come out as arrays of log times and
payload offsets, from the chunk's message index when there is one: no message is
parsed unless the caller asks for it.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, ChunkIndex, Metadata, MetadataIndex, Schema, Statistics
from numpy.typing import NDArray

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
_DATA_END_SIZE = 1 + 8 + 4
_MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log/publish time
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 0x03, 0x04, 0x05, 0x06, 0x07
OP_FOOTER, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x02, 0x08, 0x0B, 0x0C, 0x0D
OP_DATA_END = 0x0F


class McapDamage(Exception):
    """What makes a file unreadable: `kind` is one of `tables.ERROR_KINDS`."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind, self.message = kind, message
        super().__init__(message)


@dataclass(frozen=True)
class ChannelInfo:
    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str


@dataclass(frozen=True)
class Spans:
    """Messages of one channel in one chunk: log times and payload [start, end) offsets."""

    times: NDArray[np.int64]
    starts: NDArray[np.int64]
    ends: NDArray[np.int64]

    def payloads(self, data: bytes) -> list[bytes]:
        return [data[a:b] for a, b in zip(self.starts.tolist(), self.ends.tolist(), strict=True)]


_NO_SPANS = Spans(*(np.zeros(0, np.int64) for _ in range(3)))


@dataclass
class ChunkRef:
    offset: int  # of the chunk record's content in the file
    message_indexes: dict[int, int] | None  # channel id -> offset of its MessageIndex record


@dataclass
class McapFile:
    data: bytes
    complete: bool  # False: cut short, read up to its last complete record
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    statistics: Statistics | None = None
    _schemas: dict[int, Schema] = field(default_factory=dict)
    _decompressor: zstandard.ZstdDecompressor = field(default_factory=zstandard.ZstdDecompressor)

    @staticmethod
    def parse(data: bytes) -> McapFile:
        if not data:
            raise McapDamage("empty", "empty file")
        if data[: len(MAGIC)] != MAGIC:
            raise McapDamage("not_mcap", "not an MCAP file (no MCAP magic at the start)")
        try:
            if len(data) >= 2 * len(MAGIC) + _FOOTER_SIZE and data[-len(MAGIC) :] == MAGIC:
                return _parse_complete(data)
            return _parse_stream(data, complete=False)
        except McapDamage:
            raise
        except Exception as e:
            raise McapDamage("corrupt", f"unparsable MCAP records ({type(e).__name__}: {e})") from e

    # -- building, while parsing ------------------------------------------------------

    def _record(self, op: int, start: int, end: int) -> None:
        stream = ReadDataStream(io.BytesIO(self.data[start:end]))
        if op == OP_SCHEMA:
            schema = Schema.read(stream)
            self._schemas[schema.id] = schema
        elif op == OP_CHANNEL:
            channel = Channel.read(stream)
            schema = self._schemas.get(channel.schema_id)
            self.channels[channel.id] = ChannelInfo(
                channel.id,
                channel.topic,
                channel.message_encoding,
                schema.name if schema is not None else "",
                schema.encoding if schema is not None else "",
            )
        elif op == OP_METADATA:
            metadata = Metadata.read(stream)
            self.metadata.setdefault(metadata.name, dict(metadata.metadata))
        elif op == OP_STATISTICS:
            self.statistics = Statistics.read(stream)
        elif op == OP_CHUNK_INDEX:
            index = ChunkIndex.read(stream)
            offsets = dict(index.message_index_offsets) or None  # None: no index, walk the chunk
            self.chunks.append(ChunkRef(index.chunk_start_offset + 9, offsets))
        elif op == OP_METADATA_INDEX:
            entry = MetadataIndex.read(stream)
            op_found, length = struct.unpack_from("<BQ", self.data, entry.offset)
            if op_found != OP_METADATA:
                raise McapDamage("corrupt", f"metadata index points at record {op_found:#x}")
            self._record(OP_METADATA, entry.offset + 9, entry.offset + 9 + length)
        elif op == OP_CHUNK:
            self.chunks.append(ChunkRef(start, None))

    # -- chunks -----------------------------------------------------------------------

    def read_chunk(self, ref: ChunkRef) -> bytes:
        """The chunk's records, decompressed, after checking its CRC."""
        start, end, size, crc, name_len = struct.unpack_from("<QQQII", self.data, ref.offset)
        at = ref.offset + 32
        compression = self.data[at : at + name_len].decode()
        (length,) = struct.unpack_from("<Q", self.data, at + name_len)
        at += name_len + 8
        raw = self.data[at : at + length]
        try:
            if compression == "zstd":
                records = self._decompressor.decompress(raw, max_output_size=size)
            elif compression == "lz4":
                import lz4.frame

                records = lz4.frame.decompress(raw)
            elif compression == "":
                records = raw
            else:
                raise McapDamage("corrupt", f"unknown chunk compression {compression!r}")
        except zstandard.ZstdError as e:
            raise McapDamage("corrupt", f"chunk at byte {ref.offset} does not decompress ({e})")
        if len(records) != size:
            raise McapDamage("corrupt", f"chunk at byte {ref.offset} has the wrong size")
        if crc and zlib.crc32(records) != crc:
            raise McapDamage("crc", f"CRC mismatch in the chunk at byte {ref.offset}")
        return records

    def spans(self, ref: ChunkRef, records: bytes, channel_ids: set[int]) -> dict[int, Spans]:
        """The messages of these channels in a chunk (every channel's when the chunk has no
        message index: the chunk is walked record by record then)."""
        if ref.message_indexes is None:
            return _walk(records)
        found: dict[int, Spans] = {}
        for channel_id in channel_ids:
            offset = ref.message_indexes.get(channel_id)
            if offset is None:
                found[channel_id] = _NO_SPANS
                continue
            op, _, found_id, size = struct.unpack_from("<BQHI", self.data, offset)
            if op != OP_MESSAGE_INDEX or found_id != channel_id:
                raise McapDamage("corrupt", f"bad message index at byte {offset}")
            pairs = np.frombuffer(self.data, "<u8", count=size // 8, offset=offset + 15)
            found[channel_id] = _indexed_spans(records, pairs.reshape(-1, 2).astype(np.int64))
        return found


def _indexed_spans(records: bytes, pairs: NDArray[np.int64]) -> Spans:
    offsets = pairs[:, 1]
    array = np.frombuffer(records, np.uint8)
    if len(offsets) and (offsets.max() + _MESSAGE_HEADER > len(array) or offsets.min() < 0):
        raise McapDamage("corrupt", "message index points outside its chunk")
    if not np.all(array[offsets] == OP_MESSAGE):
        raise McapDamage("corrupt", "message index does not point at messages")
    lengths = np.ascontiguousarray(array[offsets[:, None] + np.arange(1, 9)]).view("<u8")[:, 0]
    ends = offsets + 9 + lengths.astype(np.int64)
    if len(ends) and ends.max() > len(array):
        raise McapDamage("corrupt", "a message runs past the end of its chunk")
    return Spans(pairs[:, 0], offsets + _MESSAGE_HEADER, ends)


def _walk(records: bytes) -> dict[int, Spans]:
    found: dict[int, tuple[list[int], list[int], list[int]]] = {}
    at, size, unpack = 0, len(records), struct.unpack_from
    while at + 9 <= size:
        op, length = unpack("<BQ", records, at)
        if at + 9 + length > size:
            raise McapDamage("corrupt", "a record runs past the end of its chunk")
        if op == OP_MESSAGE:
            channel_id, _, log_time = unpack("<HIQ", records, at + 9)
            times, starts, ends = found.setdefault(channel_id, ([], [], []))
            times.append(log_time)
            starts.append(at + _MESSAGE_HEADER)
            ends.append(at + 9 + length)
        at += 9 + length
    return {
        channel_id: Spans(*(np.array(column, np.int64) for column in columns))
        for channel_id, columns in found.items()
    }


def _parse_complete(data: bytes) -> McapFile:
    footer_at = len(data) - len(MAGIC) - _FOOTER_SIZE
    op, length, summary_start, summary_offsets, summary_crc = struct.unpack_from(
        "<BQQQI", data, footer_at
    )
    if op != OP_FOOTER or length != _FOOTER_SIZE - 9:
        return _parse_stream(data, complete=False)  # no footer: torn inside the summary
    data_end_at = (summary_start or footer_at) - _DATA_END_SIZE
    op, _, data_crc = struct.unpack_from("<BQI", data, data_end_at)
    if op != OP_DATA_END:
        raise McapDamage("corrupt", "no data end record before the summary")
    if data_crc and zlib.crc32(data[:data_end_at]) != data_crc:
        raise McapDamage("crc", "CRC mismatch in the data section")
    if summary_crc and zlib.crc32(data[summary_start : footer_at + 25]) != summary_crc:
        raise McapDamage("crc", "CRC mismatch in the summary section")
    if not summary_start:
        return _parse_stream(data, complete=True)
    file = McapFile(data, complete=True)
    summary_end = summary_offsets or footer_at
    for op, start, end in _records(data, summary_start, summary_end):
        file._record(op, start, end)
    return file


def _parse_stream(data: bytes, *, complete: bool) -> McapFile:
    file = McapFile(data, complete=complete)
    for op, start, end in _records(data, len(MAGIC), len(data)):
        if op in (OP_DATA_END, OP_FOOTER):
            break
        file._record(op, start, end)
    return file


def _records(data: bytes, start: int, end: int) -> list[tuple[int, int, int]]:
    """(opcode, content start, content end) of the complete records in [start, end)."""
    out, at = [], start
    while at + 9 <= end:
        op, length = struct.unpack_from("<BQ", data, at)
        if at + 9 + length > end:
            break
        out.append((op, at + 9, at + 9 + length))
        at += 9 + length
    return out
