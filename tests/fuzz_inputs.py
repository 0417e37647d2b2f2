"""What the fuzz tests feed the indexer: mutations of real episode files (bytes flipped,
overwritten, inserted or deleted, the file cut short, a field made to lie), and small
generated episode files (`mcap_builder`) with any values and one hostile field."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from hypothesis import strategies as st
from mcap_builder import Lie, Message, episode_file
from mcap_builder import fields as builder_fields
from mcap_layout import Layout

from knotlog.schemas import topics
from knotlog.schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo
from knotlog.schemas.generated.knotlog.gripper_state_pb2 import GripperState
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

_HOSTILE = (0, 1, 2**15, 2**16 - 1, 2**31 - 1, 2**31, 2**32 - 1, 2**32, 2**63 - 1, 2**63)


def lies(width: int, size: int) -> st.SearchStrategy[int]:
    """A value for a field of `width` bytes in a file of `size` bytes: near the file's
    size, far beyond it, one of the edges of a width, or any."""
    values = (
        st.sampled_from([size - 1, size, size + 1, size * 1000])
        | st.sampled_from(_HOSTILE)
        | st.integers(0, 2 ** (8 * width) - 1)
    )
    return values.map(lambda value: value % 2 ** (8 * width))


Mutation = tuple[str, int, int | bytes]  # what, where, with what


@st.composite
def mutations(draw: st.DrawFn, size: int, fields: Layout) -> list[Mutation]:
    """One to four changes to a file of `size` bytes: a byte flipped, bytes overwritten,
    inserted or deleted, the file cut short, or a field (a length, an offset, a count)
    made to lie; aimed at a field's bytes half the time (`mutated` makes them)."""
    out: list[Mutation] = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "bytes", "insert", "delete", "cut", "lie"]))
        index = draw(st.integers(0, len(fields.fields) - 1))
        field = fields.fields[index]
        if kind == "lie":
            out.append(("lie", index, draw(lies(field.width, size))))
            continue
        if draw(st.booleans()):
            at = min(field.at + draw(st.integers(0, field.width - 1)), size - 1)
        else:  # past the magic (which tests of their own damage): hypothesis favours 0
            at = draw(st.integers(min(8, size - 1), size - 1))
        if kind == "flip":
            out.append((kind, at, draw(st.integers(1, 255))))
        elif kind == "bytes":
            out.append((kind, at, draw(st.binary(min_size=1, max_size=8))))
        elif kind == "insert":
            out.append((kind, at, draw(st.binary(min_size=1, max_size=64))))
        elif kind == "delete":
            out.append((kind, at, draw(st.integers(1, 64))))
        else:
            out.append((kind, at, 0))
    return out


def mutated(data: bytes, fields: Layout, changes: list[Mutation]) -> bytes:
    """`data` (whose fields are `fields`) with the `changes`, one after the other."""
    out = bytearray(data)
    for kind, where, value in changes:
        if kind == "lie":
            assert isinstance(value, int)
            field = fields.fields[where]
            if field.at + field.width <= len(out):
                out[field.at : field.at + field.width] = value.to_bytes(field.width, "little")
            continue
        at = min(where, max(len(out) - 1, 0))
        if kind == "flip" and out:
            assert isinstance(value, int)
            out[at] ^= value
        elif kind in ("bytes", "insert"):
            assert isinstance(value, bytes)
            out[at : at + (len(value) if kind == "bytes" else 0)] = value
        elif kind == "delete":
            assert isinstance(value, int)
            del out[at : at + value]
        elif kind == "cut":
            del out[at:]
    return bytes(out)


# -- generated files ------------------------------------------------------------------

_U64, _U32 = st.integers(0, 2**64 - 1), st.integers(0, 2**32 - 1)
_FRAMES = st.sampled_from([*topics.GRIPPER_FRAMES.values(), "other", ""])


def _transform(child: str, seconds: int, nanos: int, values: list[float]) -> FrameTransform:
    t = FrameTransform(child_frame_id=child)
    t.timestamp.seconds, t.timestamp.nanos = seconds, nanos
    t.translation.x, t.translation.y, t.translation.z = values[:3]
    t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = values[3:]
    return t


_PAYLOADS: dict[str, st.SearchStrategy[Any]] = {
    topics.STEP_RESULT.name: st.builds(
        StepResult, index=_U32, start_time_ns=_U64, end_time_ns=_U64, label=st.text(max_size=4)
    ),
    topics.EPISODE_INFO.name: st.builds(EpisodeInfo, overhand=st.booleans(), steps=_U32),
    topics.SCENE_POINTS.name: st.builds(PointCloud, point_stride=_U32, data=st.binary()),
    topics.GRIPPER_TRANSFORMS.name: st.builds(
        FrameTransforms,
        transforms=st.lists(
            st.builds(
                _transform,
                _FRAMES,
                st.integers(-(2**63), 2**63 - 1),
                st.integers(-(2**31), 2**31 - 1),
                st.lists(st.floats(), min_size=7, max_size=7),
            ),
            max_size=3,
        ),
    ),
    **{
        t.name: st.builds(GripperState, aperture_m=st.floats(), closed=st.booleans())
        for t in topics.GRIPPER_STATES.values()
    },
}


def _varint(value: int) -> bytes:
    out = bytearray()
    while value >= 0x80:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    return bytes([*out, value])


# Protobuf-shaped bytes: fields of any number and wire type, each with a varint (a value or
# a length, any of 64 bits) and some bytes after it, whether they fit or not.
_FIELDS = st.lists(
    st.tuples(
        st.integers(0, 20), st.integers(0, 7), _U64 | st.integers(0, 20), st.binary(max_size=9)
    ),
    max_size=6,
).map(lambda fields: b"".join(_varint(n << 3 | w) + _varint(v) + b for n, w, v, b in fields))


@st.composite
def _message(draw: st.DrawFn) -> Message:
    topic = draw(st.sampled_from(sorted(_PAYLOADS)))
    valid = _PAYLOADS[topic].map(lambda m: m.SerializeToString())
    payload = draw(valid | _FIELDS | st.binary(max_size=40))
    return Message(topic, draw(_U64 | st.integers(0, 10**6)), payload)


@dataclass(frozen=True)
class Generated:
    messages: list[Message]
    options: dict[str, Any]
    lie: Lie | None

    def file(self) -> bytes:
        return episode_file(self.messages, lie=self.lie, **self.options)


@st.composite
def generated(draw: st.DrawFn) -> Generated:
    """A small knotlog episode file (`mcap_builder`): messages of the indexed topics with
    any values (or any bytes), chunked, compressed and indexed in any way, and one of its
    fields (a record, string or map length, a chunk size, a count, an offset) lying."""
    messages = draw(st.lists(_message(), max_size=10))
    options = {
        "chunked": draw(st.integers(0, 9)) > 0,  # one in ten: messages outside chunks
        "chunk_messages": draw(st.integers(1, 6)),
        "chunk_index": draw(st.booleans()),
        "compression": draw(st.sampled_from(["", "zstd", "lz4"])),
        "zstd_content_size": draw(st.booleans()),
        "message_index": draw(st.booleans()),
        "statistics": draw(st.booleans()),
    }
    written = builder_fields(messages, **options)
    lie = None
    if draw(st.integers(0, 9)):  # one in ten: no lie
        name = draw(st.sampled_from(sorted(written)))
        size = len(episode_file(messages, **options))
        lie = (name, draw(st.integers(0, written[name] - 1)), draw(lies(8, size)))
    return Generated(messages, options, lie)
