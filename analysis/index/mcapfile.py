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

from analysis.index.errors import DamagedFileError
from analysis.index.spans import (
    NO_SPANS,
    OP_CHANNEL,
    OP_SCHEMA,
    Spans,
    indexed,
    walk,
)

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary start, summary offset start, crc
_DATA_END_SIZE = 1 + 8 + 4
OP_FOOTER, OP_CHUNK = 0x02, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS = 0x07, 0x08, 0x0B
OP_METADATA, OP_METADATA_INDEX, OP_DATA_END = 0x0C, 0x0D, 0x0F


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
        stream = ReadDataStream(io.BytesIO((self.data if data is None else data)[start:end]))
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
        compression = self.data[at : at + name_len].decode()
        (length,) = struct.unpack_from("<Q", self.data, at + name_len)
        at += name_len + 8
        raw = self.data[at : at + length]
        try:
            if compression == "zstd":
                records = self._decompressor.decompress(raw, max_output_size=size)
            elif compression == "lz4":
                import lz4.frame  # type: ignore[import-untyped]

                records = lz4.frame.decompress(raw)
            elif compression == "":
                records = raw
            else:
                raise DamagedFileError("corrupt", f"unknown chunk compression {compression!r}")
        except zstandard.ZstdError as e:
            why = f"chunk at byte {ref.offset} does not decompress ({e})"
            raise DamagedFileError("corrupt", why) from e
        if len(records) != size:
            raise DamagedFileError("corrupt", f"chunk at byte {ref.offset} has the wrong size")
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
            op, _, found_id, size = struct.unpack_from("<BQHI", self.data, offset)
            if op != OP_MESSAGE_INDEX or found_id != channel_id:
                raise DamagedFileError("corrupt", f"bad message index at byte {offset}")
            pairs = np.frombuffer(self.data, "<u8", count=size // 8, offset=offset + 15)
            found[channel_id] = indexed(records, pairs.reshape(-1, 2).astype(np.int64))
        return found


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
        raise DamagedFileError("corrupt", "no data end record before the summary")
    if data_crc and zlib.crc32(data[:data_end_at]) != data_crc:
        raise DamagedFileError("crc", "CRC mismatch in the data section")
    if summary_crc and zlib.crc32(data[summary_start : footer_at + 25]) != summary_crc:
        raise DamagedFileError("crc", "CRC mismatch in the summary section")
    if not summary_start:
        return _parse_stream(data, complete=True)
    file = McapFile(data, complete=True)
    summary_end = summary_offsets or footer_at
    for op, start, end in _records(data, summary_start, summary_end):
        file._record(op, start, end)
    return file


def _parse_stream(data: bytes, *, complete: bool) -> McapFile:
    """Record by record, without the summary: chunks are read as they come, since the
    channels (and schemas) may be defined only inside them."""
    file = McapFile(data, complete=complete)
    for op, start, end in _records(data, len(MAGIC), len(data)):
        if op in (OP_DATA_END, OP_FOOTER):
            break
        file._record(op, start, end)
        if op == OP_CHUNK:
            ref = file.chunks[-1]
            ref.records = file.read_chunk(ref)
            ref.walked = walk(ref.records, file._record)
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
