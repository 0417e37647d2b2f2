"""Where the fields of an MCAP file lie, read from the MCAP specification and nothing of
the indexer's code: each record's opcode, length and fields (offset, width, whether it
is a length prefix), the records inside uncompressed chunks included, and the CRCs.
The fuzz tests use it to aim their mutations and to turn the CRCs off."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_CHUNK, OP_DATA_END = 0x02, 0x06, 0x0F
# Each record's fields, in order (the MCAP spec): 1, 2, 4, 8: a little-endian integer of
# that many bytes; s: bytes after a u32 length (a string, map or array); l: after a u64.
_FIELDS = {
    0x01: "ss",  # header: profile, library
    0x02: "884",  # footer: summary start, summary offset start, summary CRC
    0x03: "2sss",  # schema: id, name, encoding, data
    0x04: "22sss",  # channel: id, schema id, topic, message encoding, metadata
    0x05: "2488",  # message: channel id, sequence, log time, publish time (then data)
    0x06: "8884sl",  # chunk: start, end, uncompressed size, CRC, compression, records
    0x07: "2s",  # message index: channel id, (time, offset) pairs
    0x08: "8888s8s88",  # chunk index: times, offset, length, index offsets, ..., sizes
    0x0B: "82444488s",  # statistics: counts, times, channel message counts
    0x0C: "ss",  # metadata: name, map
    0x0D: "88s",  # metadata index: offset, length, name
    0x0E: "188",  # summary offset: opcode, group start, group length
    0x0F: "4",  # data end: data section CRC
}
_CRC_FIELD = {OP_FOOTER: 2, OP_CHUNK: 3, OP_DATA_END: 0}  # which field is a CRC


@dataclass(frozen=True)
class Field:
    at: int  # offset in the file
    width: int  # bytes
    length: bool  # a length prefix (of a record, a string, a map or an array)
    op: int  # of its record


@dataclass(frozen=True)
class Layout:
    fields: list[Field]  # every record's length and fields, in file order
    crcs: list[Field]  # every CRC field


def layout(data: bytes) -> Layout:
    fields: list[Field] = []
    crcs: list[Field] = []
    for op, start, end in _records(data, len(MAGIC), len(data)):
        fields.append(Field(start - 8, 8, True, op))
        for index, found in enumerate(_fields(data, op, start, end)):
            fields.append(found)
            if _CRC_FIELD.get(op) == index:
                crcs.append(found)
        if op == OP_CHUNK:
            chunk = _chunk_records(data, start, end)
            if chunk is not None:  # uncompressed: its records lie in the file as they are
                for inner_op, inner_start, inner_end in _records(data, *chunk):
                    fields.append(Field(inner_start - 8, 8, True, inner_op))
                    fields.extend(_fields(data, inner_op, inner_start, inner_end))
        if op == OP_FOOTER:
            break
    return Layout(fields, crcs)


def without_crcs(data: bytes) -> bytes:
    """`data` with every CRC field 0 ("not computed"): damage meets the parsers, not a
    CRC check."""
    out = bytearray(data)
    for crc in layout(data).crcs:
        out[crc.at : crc.at + crc.width] = bytes(crc.width)
    return bytes(out)


def _records(data: bytes, start: int, end: int) -> Iterator[tuple[int, int, int]]:
    at = start
    while at + 9 <= end:
        op, length = struct.unpack_from("<BQ", data, at)
        if at + 9 + length > end:
            return
        yield op, at + 9, at + 9 + length
        at += 9 + length


def _fields(data: bytes, op: int, start: int, end: int) -> Iterator[Field]:
    at = start
    for code in _FIELDS.get(op, ""):
        width = {"s": 4, "l": 8}.get(code, int(code) if code.isdigit() else 0)
        if at + width > end:
            return
        yield Field(at, width, code in "sl", op)
        if code in "sl":
            (n,) = struct.unpack_from("<I" if code == "s" else "<Q", data, at)
            at += n
        at += width


def _chunk_records(data: bytes, start: int, end: int) -> tuple[int, int] | None:
    """[start, end) of an uncompressed chunk's records in the file; None if compressed."""
    (name_length,) = struct.unpack_from("<I", data, start + 28)
    if name_length != 0 or start + 40 > end:
        return None
    (length,) = struct.unpack_from("<Q", data, start + 32)
    return (start + 40, min(start + 40 + length, end))
