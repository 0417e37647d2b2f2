"""Small knotlog-shaped MCAP files written field by field, so that any field can lie:
`episode_file(messages, lie=("chunk.uncompressed_size", 0, 2**40))` writes a file whose
first chunk claims 2**40 bytes, every CRC still right (they are computed over what is
written, lies included). Chunks are uncompressed, zstd (frames of raw blocks, with or
without a content size, which can lie too: "zstd.content_size") or lz4."""

from __future__ import annotations

import dataclasses
import struct
import zlib
from collections import Counter
from dataclasses import dataclass
from typing import Any

import lz4.frame  # type: ignore[import-untyped]

from knotlog.schemas import SCHEMA_VERSION, topics

MAGIC = b"\x89MCAP0\r\n"
# The topics the indexer reads, as channels 1, 2, ... (schema i: channel i's).
TOPICS = (
    topics.STEP_RESULT,
    topics.EPISODE_INFO,
    topics.SCENE_POINTS,
    topics.GRIPPER_TRANSFORMS,
    *topics.GRIPPER_STATES.values(),
)
CHANNELS = {topic.name: i for i, topic in enumerate(TOPICS, 1)}
Lie = tuple[str, int, int]  # field name, which occurrence of it (from 0), the value written


@dataclass
class _Writer:
    lie: Lie | None
    out: bytearray = dataclasses.field(default_factory=bytearray)
    seen: Counter[str] = dataclasses.field(default_factory=Counter)

    def int(self, name: str, form: str, value: int) -> bytes:
        """A field's bytes: `value`, or the lie when this is the lying field."""
        occurrence, self.seen[name] = self.seen[name], self.seen[name] + 1
        if self.lie is not None and self.lie[:2] == (name, occurrence):
            value = self.lie[2] % 2 ** (8 * struct.calcsize(form))
        return struct.pack(form, value)

    def prefixed(self, name: str, data: bytes, form: str = "<I") -> bytes:
        return self.int(f"{name}.length", form, len(data)) + data

    def record(self, name: str, op: int, *parts: bytes) -> bytes:
        content = b"".join(parts)
        return bytes([op]) + self.int(f"{name}.record_length", "<Q", len(content)) + content

    def map(self, name: str, pairs: dict[int, int]) -> bytes:
        entries = b"".join(
            struct.pack("<H", k) + self.int(f"{name}.value", "<Q", v) for k, v in pairs.items()
        )
        return self.prefixed(name, entries)


def _zstd(data: bytes, content_size: int | None) -> bytes:
    """A zstd frame of raw blocks: with a content size (8 bytes, single segment) or with
    none (a 128 KiB window)."""
    # no content size and a window of 2**17 bytes, or an 8-byte content size
    header = b"\x00\x38" if content_size is None else b"\xe0" + struct.pack("<Q", content_size)
    blocks, pieces = [], [data[i : i + (1 << 17)] for i in range(0, len(data), 1 << 17)]
    for i, piece in enumerate(pieces or [b""]):
        last = i == max(len(pieces), 1) - 1
        blocks.append((len(piece) << 3 | last).to_bytes(3, "little") + piece)
    return struct.pack("<I", 0xFD2FB528) + header + b"".join(blocks)


@dataclass(frozen=True)
class Message:
    topic: str
    log_time: int
    data: bytes


def episode_file(messages: list[Message], **options: Any) -> bytes:
    """A knotlog episode file of these messages (the options: `written`'s)."""
    return written(messages, **options).out


def fields(messages: list[Message], **options: Any) -> Counter[str]:
    """The fields `episode_file` writes for these messages and options (name: how many)."""
    return written(messages, **options).seen


def written(
    messages: list[Message],
    *,
    chunked: bool = True,
    chunk_messages: int = 4,
    chunk_index: bool = True,
    compression: str = "zstd",
    zstd_content_size: bool = True,
    message_index: bool = True,
    statistics: bool = True,
    metadata: dict[str, str] | None = None,
    lie: Lie | None = None,
) -> _Writer:
    """The file: `chunk_messages` messages to a chunk (`chunked`; or none in chunks),
    compressed with `compression` ("", "zstd", "lz4"), chunk index records in the summary
    or not, each chunk's messages in message index records or not, a statistics record or
    not, `metadata` in the `episode` metadata record, and the `lie`."""
    w = _Writer(lie)
    episode = {"schema_version": str(SCHEMA_VERSION), "seed": "7", **(metadata or {})}
    w.out += MAGIC + w.record(
        "header", 0x01, w.prefixed("profile", b""), w.prefixed("library", b"t")
    )
    w.out += b"".join(_definitions(w, "data"))
    chunk_indexes, counts = [], Counter[int]()
    if not chunked:
        w.out += b"".join(_message(w, m, counts) for m in messages)
    for first in range(0, len(messages) if chunked else 0, chunk_messages):
        chunk_indexes.append(
            _chunk(
                w,
                messages[first : first + chunk_messages],
                counts,
                compression=compression,
                content_size=zstd_content_size,
                message_index=message_index,
            )
        )
    metadata_at = len(w.out)
    pairs = b"".join(
        w.prefixed("key", k.encode()) + w.prefixed("value", v.encode()) for k, v in episode.items()
    )
    w.out += w.record("metadata", 0x0C, w.prefixed("name", b"episode"), w.prefixed("map", pairs))
    metadata_length = len(w.out) - metadata_at
    w.out += w.record("data_end", 0x0F, w.int("data_crc", "<I", zlib.crc32(w.out)))
    summary_at = len(w.out)
    w.out += b"".join(_definitions(w, "summary"))
    if statistics:
        times = [m.log_time for m in messages] or [0]
        w.out += w.record(
            "statistics",
            0x0B,
            w.int("statistics.message_count", "<Q", len(messages)),
            struct.pack("<HIIII", len(TOPICS), len(TOPICS), 0, 1, len(chunk_indexes)),
            w.int("statistics.start", "<Q", min(times)),
            w.int("statistics.end", "<Q", max(times)),
            w.map("statistics.counts", dict(counts)),
        )
    w.out += w.record(
        "metadata_index",
        0x0D,
        w.int("metadata_index.offset", "<Q", metadata_at),
        w.int("metadata_index.length", "<Q", metadata_length),
        w.prefixed("metadata_index.name", b"episode"),
    )
    w.out += b"".join(chunk_indexes) if chunk_index else b""
    footer_at = len(w.out)
    w.out += bytes([0x02]) + struct.pack("<Q", 20)
    w.out += w.int("footer.summary_start", "<Q", summary_at) + struct.pack("<Q", 0)
    w.out += w.int("footer.crc", "<I", zlib.crc32(w.out[summary_at : footer_at + 25])) + MAGIC
    return w


def _definitions(w: _Writer, where: str) -> list[bytes]:
    out = []
    for i, topic in enumerate(TOPICS, 1):
        out.append(
            w.record(
                f"{where}.schema",
                0x03,
                struct.pack("<H", i),
                w.prefixed("schema.name", topic.schema.encode()),
                w.prefixed("schema.encoding", b"protobuf"),
                w.prefixed("schema.data", b""),
            )
        )
        out.append(
            w.record(
                f"{where}.channel",
                0x04,
                w.int("channel.id", "<H", i),
                struct.pack("<H", i),
                w.prefixed("channel.topic", topic.name.encode()),
                w.prefixed("channel.encoding", b"protobuf"),
                w.prefixed("channel.metadata", b""),
            )
        )
    return out


def _message(w: _Writer, m: Message, counts: Counter[int]) -> bytes:
    channel = CHANNELS[m.topic]
    counts[channel] += 1
    header = struct.pack("<HIQQ", channel, 0, m.log_time, m.log_time)
    return w.record("message", 0x05, header, m.data)


def _chunk(
    w: _Writer,
    messages: list[Message],
    counts: Counter[int],
    *,
    compression: str,
    content_size: bool,
    message_index: bool,
) -> bytes:
    """Writes a chunk and its message indexes; returns its chunk index record."""
    records, offsets = bytearray(), dict[int, list[tuple[int, int]]]()
    for m in messages:
        offsets.setdefault(CHANNELS[m.topic], []).append((m.log_time, len(records)))
        records += _message(w, m, counts)
    if compression == "zstd":
        size = w.int("zstd.content_size", "<Q", len(records))
        packed = _zstd(bytes(records), struct.unpack("<Q", size)[0] if content_size else None)
    elif compression == "lz4":
        packed = lz4.frame.compress(bytes(records))
    else:
        packed = bytes(records)
    times = [m.log_time for m in messages] or [0]
    chunk_at = len(w.out)
    w.out += w.record(
        "chunk",
        0x06,
        struct.pack("<QQ", min(times), max(times)),
        w.int("chunk.uncompressed_size", "<Q", len(records)),
        w.int("chunk.crc", "<I", zlib.crc32(records)),
        w.prefixed("chunk.compression", compression.encode()),
        w.prefixed("chunk.records", packed, "<Q"),
    )
    chunk_length = len(w.out) - chunk_at
    index_offsets, index_at = {}, len(w.out)
    for channel, entries in sorted(offsets.items()) if message_index else ():
        index_offsets[channel] = len(w.out)
        pairs = b"".join(
            struct.pack("<Q", t) + w.int("message_index.offset", "<Q", o) for t, o in entries
        )
        w.out += w.record(
            "message_index",
            0x07,
            w.int("message_index.channel", "<H", channel),
            w.prefixed("message_index.entries", pairs),
        )
    return w.record(
        "chunk_index",
        0x08,
        struct.pack("<QQ", min(times), max(times)),
        w.int("chunk_index.chunk_start", "<Q", chunk_at),
        w.int("chunk_index.chunk_length", "<Q", chunk_length),
        w.map("chunk_index.message_indexes", index_offsets),
        w.int("chunk_index.index_length", "<Q", len(w.out) - index_at),
        w.prefixed("chunk_index.compression", compression.encode()),
        w.int("chunk_index.compressed_size", "<Q", len(packed)),
        w.int("chunk_index.uncompressed_size", "<Q", len(records)),
    )
