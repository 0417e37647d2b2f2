"""Where a chunk's messages lie: per channel, their log times and payload offsets in
the decompressed chunk, from the chunk's message index (`indexed`) or by walking its
records (`walk`), and their payloads gathered end to end (`Spans.joined`)."""

from __future__ import annotations

import struct
from array import array
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from mcap.opcode import Opcode
from numpy.typing import NDArray

from knotlog.schemas.mcapio.damage import DamagedFileError

# The mcap library's opcodes, as plain ints: compared once per record in `walk`'s loop.
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = (
    int(op) for op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)
)
MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log/publish time
Definition = Callable[[int, int, int, bytes], None]  # (opcode, start, end, records)


@dataclass(frozen=True)
class Spans:
    """Messages of one channel in one chunk: log times and payload [start, end) offsets."""

    times: NDArray[np.int64]
    starts: NDArray[np.int64]
    ends: NDArray[np.int64]

    def shifted(self, by: int) -> Spans:
        return Spans(self.times, self.starts + by, self.ends + by)

    def payloads(self, data: bytes) -> list[bytes]:
        return [data[a:b] for a, b in zip(self.starts.tolist(), self.ends.tolist(), strict=True)]


NO_SPANS = Spans(*(np.zeros(0, np.int64) for _ in range(3)))


def log_times(times: NDArray[np.uint64]) -> NDArray[np.int64]:
    """Messages' log times (MCAP's u64) as the index holds them (BIGINT ns), checked."""
    if len(times) and int(times.max()) >= 2**63:
        raise DamagedFileError(
            "corrupt", f"a message's log time, {int(times.max())} ns, is beyond the index's range"
        )
    return times.astype(np.int64)


def indexed(records: bytes, pairs: NDArray[np.uint64]) -> Spans:
    """The messages a chunk's message index lists ((log time, offset) pairs), checked."""
    times, offsets = log_times(pairs[:, 0]), pairs[:, 1].astype(np.int64)
    array = np.frombuffer(records, np.uint8)
    if len(offsets) and (offsets.max() + MESSAGE_HEADER > len(array) or offsets.min() < 0):
        raise DamagedFileError("corrupt", "message index points outside its chunk")
    if not np.all(array[offsets] == OP_MESSAGE):
        raise DamagedFileError("corrupt", "message index does not point at messages")
    lengths = np.ascontiguousarray(array[offsets[:, None] + np.arange(1, 9)]).view("<u8")[:, 0]
    ends = offsets + 9 + lengths.astype(np.int64)
    if len(ends) and (ends.max() > len(array) or (lengths < MESSAGE_HEADER - 9).any()):
        raise DamagedFileError("corrupt", "a message runs past the end of its chunk")
    return Spans(times, offsets + MESSAGE_HEADER, ends)


def walk(records: bytes, on_definition: Definition | None = None) -> dict[int, Spans]:
    """Every channel's messages in a chunk; its schema and channel records go to
    `on_definition(opcode, start, end, records)`. The messages' times and offsets are
    gathered in arrays of machine integers (24 bytes a message, fewer than its record's
    31 or more), not lists of Python ints (some 100)."""
    found: dict[int, tuple[array[int], array[int], array[int]]] = {}
    at, size, unpack = 0, len(records), struct.unpack_from
    while at + 9 <= size:
        op, length = unpack("<BQ", records, at)
        if at + 9 + length > size:
            raise DamagedFileError("corrupt", "a record runs past the end of its chunk")
        if op == OP_MESSAGE:
            if length < MESSAGE_HEADER - 9:
                raise DamagedFileError("corrupt", "a message record shorter than its header")
            channel_id, _, log_time = unpack("<HIQ", records, at + 9)
            columns = found.get(channel_id)
            if columns is None:
                columns = found[channel_id] = (array("Q"), array("q"), array("q"))
            times, starts, ends = columns
            times.append(log_time)
            starts.append(at + MESSAGE_HEADER)
            ends.append(at + 9 + length)
        elif op in (OP_SCHEMA, OP_CHANNEL) and on_definition is not None:
            on_definition(op, at + 9, at + 9 + length, records)
        at += 9 + length
    return {
        channel_id: Spans(
            log_times(np.frombuffer(times, np.uint64)),
            np.frombuffer(starts, np.int64),
            np.frombuffer(ends, np.int64),
        )
        for channel_id, (times, starts, ends) in found.items()
    }
