"""The inputs the fuzz tests (test_index_fuzz.py) found that broke the indexer, each the
smallest found: every one is a file the index reports as damaged, in one line."""

from __future__ import annotations

import contextlib
import struct

import lz4.frame  # type: ignore[import-untyped]
import numpy as np
import pytest
from fuzz_support import held, time_limit
from mcap_builder import Lie, Message, episode_file
from mcap_layout import without_crcs

from knotlog.analysis.index.scan import FileIdentity, scan
from knotlog.schemas import topics
from knotlog.schemas.generated.knotlog.step_result_pb2 import GuardChoice, StepResult
from knotlog.schemas.mcapio.damage import DamagedFileError
from knotlog.schemas.mcapio.spans import indexed, walk

STEP = StepResult(index=0, start_time_ns=1, end_time_ns=2).SerializeToString()
STEP_MESSAGE = Message(topics.STEP_RESULT.name, 1, STEP)
LZ4_MAGIC = b"\x04\x22\x4d\x18"


def _damage(data: bytes) -> DamagedFileError:
    with pytest.raises(DamagedFileError) as caught:
        scan(memoryview(data), FileIdentity("hostile.mcap", len(data), 0, "0"), 1)
    assert "\n" not in caught.value.message
    return caught.value


def test_an_lz4_chunk_that_does_not_decompress_is_damage() -> None:
    data = episode_file(
        [Message(topics.STEP_RESULT.name, 1, STEP)],
        compression="lz4",
        lie=("chunk.records.length", 0, 10),  # the frame cut short
    )
    error = _damage(data)
    assert error.kind == "corrupt" and "does not decompress" in error.message


@pytest.mark.parametrize("topic", [topics.STEP_RESULT, topics.EPISODE_INFO])
def test_a_step_result_or_episode_info_that_does_not_decode_is_damage(
    topic: topics.Topic,
) -> None:
    error = _damage(episode_file([Message(topic.name, 1, b"\x0a\x05")]))  # field cut short
    assert error.kind == "corrupt" and topic.schema in error.message


@pytest.mark.parametrize("payload", [b"\x80", b"\x25\x00"])  # a varint, a fixed32 cut short
def test_a_scene_cloud_cut_short_is_damage(payload: bytes) -> None:
    error = _damage(episode_file([Message(topics.SCENE_POINTS.name, 1, payload)]))
    assert error.kind == "corrupt" and "PointCloud" in error.message


@pytest.mark.parametrize("indexed", [True, False])  # read through message indexes, or walked
def test_a_log_time_beyond_the_index_range_is_damage(indexed: bool) -> None:
    data = episode_file(
        [Message(topics.STEP_RESULT.name, 2**63, STEP)], message_index=indexed, statistics=indexed
    )
    error = _damage(data)
    assert error.kind == "corrupt" and str(2**63) in error.message


def _forged_lz4_content_size(frame: bytes, size: int) -> bytes:
    """An lz4 frame (with a content size) claiming `size` bytes: its header checksum found
    by trying each of its 256 values."""
    forged = bytearray(frame)
    forged[6:14] = size.to_bytes(8, "little")
    for checksum in range(256):
        forged[14] = checksum
        with contextlib.suppress(RuntimeError):
            lz4.frame.get_frame_info(bytes(forged))
            return bytes(forged)
    raise AssertionError("no header checksum fits")


def _lz4_claiming(size: int) -> bytes:
    """A file of one lz4 chunk whose frame header claims `size` bytes (CRCs off)."""
    data = bytearray(episode_file([STEP_MESSAGE], compression="lz4"))
    at = data.index(LZ4_MAGIC)
    frame = _forged_lz4_content_size(bytes(data[at : at + 15]), size)
    data[at : at + 15] = frame
    return without_crcs(bytes(data))


@pytest.mark.parametrize(
    "data",
    [
        # a zstd frame without a content size, in a chunk that claims 2**40 bytes
        episode_file(
            [STEP_MESSAGE], zstd_content_size=False, lie=("chunk.uncompressed_size", 0, 2**40)
        ),
        # the chunk's size true, its zstd frame's or its lz4 frame's a lie
        episode_file([STEP_MESSAGE], lie=("zstd.content_size", 0, 2**40)),
        _lz4_claiming(2**40),
    ],
    ids=["chunk", "zstd frame", "lz4 frame"],
)
def test_a_hostile_chunk_size_allocates_nothing_large(data: bytes) -> None:
    error, peak = held(lambda: _damage(data))
    assert error.kind == "corrupt" and peak < 1 << 20


def _message_record(
    channel: int, log_time: int, payload: bytes, *, length: int | None = None
) -> bytes:
    content = struct.pack("<HIQQ", channel, 0, log_time, log_time) + payload
    return b"\x05" + struct.pack("<Q", len(content) if length is None else length) + content


def test_a_message_record_shorter_than_a_message_header_is_damage() -> None:
    # a message record of length 0, then a whole one: what follows the opcode and length
    # is the next record, not a channel id, a sequence number and times
    records = b"\x05" + bytes(8) + _message_record(1, 5, STEP)
    with pytest.raises(DamagedFileError, match="shorter than its header"):
        walk(records)
    with pytest.raises(DamagedFileError, match="runs past the end"):
        indexed(records, np.array([[5, 0]], np.uint64))


@pytest.mark.parametrize(
    ("message", "lie"),
    [
        (Message(topics.STEP_RESULT.name, 1, StepResult(index=2**31).SerializeToString()), None),
        (
            Message(
                topics.STEP_RESULT.name, 1, StepResult(start_time_ns=2**63).SerializeToString()
            ),
            None,
        ),
        (
            Message(
                topics.STEP_RESULT.name, 1, StepResult(end_time_ns=2**64 - 1).SerializeToString()
            ),
            None,
        ),
        (
            Message(
                topics.STEP_RESULT.name,
                1,
                StepResult(guard=GuardChoice(chosen=2**32 - 1)).SerializeToString(),
            ),
            None,
        ),
        (STEP_MESSAGE, ("statistics.message_count", 0, 2**63)),
        (STEP_MESSAGE, ("statistics.start", 0, 2**63)),
        (STEP_MESSAGE, ("statistics.end", 0, 2**64 - 1)),
        (STEP_MESSAGE, ("statistics.counts.value", 0, 2**63)),
    ],
)
def test_a_number_too_large_for_its_column_is_damage_not_a_failed_batch(
    message: Message, lie: Lie | None
) -> None:
    error = _damage(episode_file([message], lie=lie))
    assert error.kind == "corrupt" and "is out of range" in error.message


@pytest.mark.parametrize(
    "lie",
    [
        ("chunk_index.chunk_start", 0, 2**63 - 1),  # past the end of the file
        ("chunk_index.chunk_start", 0, 8),  # at the header record
        ("chunk_index.message_indexes.value", 0, 2**63),  # past the end of the file
        ("message_index.entries.length", 0, 8),  # half an entry
    ],
)
def test_an_index_pointing_anywhere_but_at_its_record_is_damage(lie: Lie) -> None:
    error = _damage(episode_file([STEP_MESSAGE], lie=lie))
    assert error.kind == "corrupt" and (
        "chunk index" in error.message or "message index" in error.message
    )


def test_a_data_end_record_of_the_wrong_length_is_damage() -> None:
    # its length is under no CRC (the data section's ends before it, the summary's after)
    error = _damage(episode_file([STEP_MESSAGE], lie=("data_end.record_length", 0, 5)))
    assert error.kind == "corrupt" and "no data end record" in error.message


def _steps(data: bytes) -> int:
    found = scan(memoryview(data), FileIdentity("valid.mcap", len(data), 0, "0"), 1)
    assert found.status == "ok"
    return found.rows["steps"].num_rows


def test_a_file_without_chunk_indexes_is_read_through_its_chunks() -> None:
    # the mcap library reads such a file linearly; the index made it "unparsable chunk
    # (IndexError: list index out of range)"
    messages = [Message(topics.STEP_RESULT.name, i, STEP) for i in range(3)]
    assert _steps(episode_file(messages, chunk_index=False)) == 3


def test_a_file_with_no_messages_is_an_episode_of_no_steps() -> None:
    assert _steps(episode_file([])) == 0


def test_messages_outside_chunks_are_not_indexed_as_an_episode_without_them() -> None:
    error = _damage(episode_file([STEP_MESSAGE], chunked=False))
    assert error.kind == "not_knotlog" and "1 messages outside chunks" in error.message


@pytest.mark.parametrize("topic", [topics.GRIPPER_TRANSFORMS, topics.GRIPPER_STATES["left"]])
def test_a_field_length_of_2_to_the_63_is_damage_not_a_walk_back_forever(
    topic: topics.Topic,
) -> None:
    # field 1, length-delimited, of length 2**64 - 11 (-11 as an int64) in a 10-byte
    # varint: its end was the field's own start, so it was read again and again
    payload = b"\x0a" + b"\xf5" + b"\xff" * 8 + b"\x01"
    with time_limit(10):
        error = _damage(episode_file([Message(topic.name, 1, payload)]))
    assert error.kind == "corrupt" and "field length out of range" in error.message


def test_walking_a_chunk_holds_less_than_its_records() -> None:
    # a chunk of empty messages (31 bytes each), as a decompression bomb would inflate to:
    # walked into lists of Python ints, its messages' times and offsets held 3.6 times
    # the records (now 1.05), so indexing such a file held 4.7 times what its chunks
    # inflated to (now 3.6)
    records = b"".join(_message_record(1, i % 7, b"") for i in range(100_000))
    found, peak = held(lambda: walk(records))
    assert len(found[1].times) == 100_000
    assert peak < 1.5 * len(records)
