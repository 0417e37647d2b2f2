"""Protobuf decoding in bulk, for the indexer's hot path.

Decoding thousands of small messages one `FromString` and a few attribute reads at a
time costs more than everything else the indexer does, so the many messages of a topic
are decoded at once with numpy, from their payloads laid end to end and their sizes:
`fields` walks the top-level fields of every message in lockstep (round k: the k-th field
of each), which gives the transforms inside FrameTransforms, then each transform's
timestamp, child frame, translation and rotation, and a GripperState's aperture and
closed flag; the poses' doubles and the timestamps' varints are read with numpy too.
Point-cloud payloads are never parsed: `cloud_size` walks a cloud's top-level fields and
skips its `data` by length."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError
from numpy.typing import NDArray

_T = descriptor_pb2.FieldDescriptorProto
_FLAT_MESSAGES: dict[str, list[tuple[str, int, int, int, str]]] = {
    # name: [(field, number, label, type, message type)]
    "Vec4": [(n, i + 1, _T.LABEL_OPTIONAL, _T.TYPE_DOUBLE, "") for i, n in enumerate("xyzw")],
}
_PACKAGE = "knotlog_index_flat"


def _flat_classes() -> dict[str, Any]:
    file = descriptor_pb2.FileDescriptorProto(
        name=f"{_PACKAGE}.proto", package=_PACKAGE, syntax="proto3"
    )
    for name, fields in _FLAT_MESSAGES.items():
        message = file.message_type.add(name=name)
        for field_name, number, label, kind, type_name in fields:
            added = message.field.add(name=field_name, number=number, label=label, type=kind)
            if type_name:
                added.type_name = f".{_PACKAGE}.{type_name}"
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    return {
        name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{_PACKAGE}.{name}"))
        for name in _FLAT_MESSAGES
    }


_CLASSES = _flat_classes()


def _parse(name: str, data: bytes) -> Any:
    try:
        return _CLASSES[name].FromString(data)
    except DecodeError as e:
        raise ValueError(f"cannot decode {name} messages: {e}") from e


def _vectors(joined: bytes, lengths: NDArray[np.int64], n: int) -> NDArray[np.float64]:
    """(len(lengths), n) doubles from encoded Vector3 (n=3) or Quaternion (n=4) messages
    laid end to end (`lengths`: their sizes).

    Every field of these is a double (wire type 1: a key byte, then 8 bytes), so an
    encoding is a run of 9-byte cells, whichever fields proto3 left out (those that are
    exactly 0): numpy reads them all at once. Anything else is parsed one by one."""
    out = np.zeros((len(lengths), n))
    cells = np.frombuffer(joined, np.uint8)
    if len(cells) % 9 == 0 and not np.any(lengths % 9):
        cells = cells.reshape(-1, 9)
        keys = cells[:, 0].astype(np.int64)
        field = (keys >> 3) - 1
        if np.all((keys & 7) == 1) and np.all((field >= 0) & (field < n)):
            rows = np.repeat(np.arange(len(lengths)), lengths // 9)
            out[rows, field] = np.ascontiguousarray(cells[:, 1:]).view("<f8")[:, 0]
            return out
    bounds = np.cumsum(lengths).tolist()
    blobs = [joined[a:b] for a, b in zip([0, *bounds[:-1]], bounds, strict=True)]
    for i, blob in enumerate(blobs):
        vec = _parse("Vec4", blob)
        out[i] = (vec.x, vec.y, vec.z, vec.w)[:n]
    return out


def _timestamps(joined: bytes, lengths: NDArray[np.int64]) -> NDArray[np.int64]:
    """Nanoseconds of encoded google.protobuf.Timestamp messages laid end to end (seconds =
    1, nanos = 2, both varints), decoded together with numpy: the bytes are split into
    varints at their last bytes (< 0x80), which alternate key, value within each message."""
    data = np.frombuffer(joined, np.uint8).astype(np.int64)
    out = np.zeros(len(lengths), np.int64)
    if not len(data):
        return out
    last = data < 0x80
    token = np.concatenate([[0], np.cumsum(last)[:-1]])  # varint number of each byte
    first = np.concatenate([[True], last[:-1]])
    shift = np.arange(len(data)) - np.maximum.accumulate(np.where(first, np.arange(len(data)), 0))
    values = np.zeros(int(token[-1]) + 1, np.int64)
    np.add.at(values, token, (data & 0x7F) << (7 * shift))
    message = np.repeat(np.arange(len(lengths)), lengths)[np.flatnonzero(first)]
    if not (last[-1] and np.all(lengths[lengths > 0] >= 2)):
        raise ValueError("cannot decode google.protobuf.Timestamp: truncated varint")
    keys, vals, owner = values[0::2], values[1::2], message[0::2]
    paired = len(keys) == len(vals) and np.all(owner == message[1::2])
    if not paired or np.any((keys != 8) & (keys != 16)):
        raise ValueError("cannot decode google.protobuf.Timestamp: unexpected fields")
    np.add.at(out, owner, np.where(keys == 8, vals * 1_000_000_000, vals))
    return out


_LENGTH_DELIMITED = 2  # wire type
Fields = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]


def _varints(data: NDArray[np.uint8], at: NDArray[np.int64]) -> tuple[NDArray[np.int64], ...]:
    """The varints starting at offsets `at` of `data`, read together: values, offsets after."""
    if len(at) and at.max() >= len(data):
        raise ValueError("truncated varint")
    first = data[at]
    value, after = first.astype(np.int64), at + 1
    live = np.flatnonzero(first >= 0x80)
    if not len(live):  # the common case: one byte each
        return value, after
    value[live] &= 0x7F
    for j in range(1, 10):
        if not len(live):
            return value, after
        where = at[live] + j
        if where.max() >= len(data):
            raise ValueError("truncated varint")
        byte = data[where].astype(np.int64)
        value[live] |= (byte & 0x7F) << (7 * j)
        done = byte < 0x80
        after[live[done]] = where[done] + 1
        live = live[~done]
    if len(live):
        raise ValueError("varint longer than 10 bytes")
    return value, after


def fields(
    data: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64]
) -> list[Fields]:
    """The top-level fields of the messages at [starts, ends) of `data`, walked in lockstep:
    round k holds the k-th field of every message that has one, as the indices of their
    messages, their keys (field number << 3 | wire type) and their values' [start, end)
    (a varint's or a fixed value's bytes, or a length-delimited field's payload)."""
    rounds: list[Fields] = []
    at, live = starts.copy(), np.flatnonzero(starts < ends)
    while len(live):
        key, after = _varints(data, at[live])
        wire = key & 7
        value_start, value_end = after, after + 8  # fixed64 unless said otherwise
        if np.any(key < 8) or np.any((wire == 3) | (wire == 4) | (wire > 5)):
            raise ValueError("unexpected wire type or field number")
        varint, nested = wire == 0, wire == _LENGTH_DELIMITED
        if np.any(varint):
            value_end[varint] = _varints(data, after[varint])[1]
        value_end[wire == 5] -= 4
        if np.any(nested):
            value_start = after.copy()
            length, value_start[nested] = _varints(data, after[nested])
            value_end[nested] = value_start[nested] + length
        if np.any(value_end > ends[live]):
            raise ValueError("truncated field")
        rounds.append((live, key, value_start, value_end))
        at[live] = value_end
        live = live[value_end < ends[live]]
    return rounds


def _gather(data: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64]) -> bytes:
    lengths = ends - starts
    before = np.cumsum(lengths) - lengths
    step = np.arange(int(lengths.sum()))
    return data[np.repeat(starts - before, lengths) + step].tobytes()


def _values(rounds: list[Fields], key: int, n: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """[start, end) of each message's (of n) field of `key` (its last, as protobuf reads a
    scalar), empty where it has none."""
    starts, ends = np.zeros(n, np.int64), np.zeros(n, np.int64)
    for message, keys, start, end in rounds:  # at most one field of a message a round
        mine = keys == key
        starts[message[mine]], ends[message[mine]] = start[mine], end[mine]
    return starts, ends


def transforms(
    joined: bytes, sizes: NDArray[np.int64], frames: Sequence[str]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """foxglove.FrameTransforms messages laid end to end (`sizes`: their lengths): per
    transform, in order, its timestamp (ns), the index of its child frame in `frames`
    (-1: another), its translation (n, 3) and its rotation xyzw (n, 4). Decoded with numpy,
    a field of every message at a time."""
    data = np.frombuffer(joined, np.uint8)
    ends = np.cumsum(sizes.astype(np.int64))
    item = _LENGTH_DELIMITED | 1 << 3  # FrameTransforms.transforms (repeated)
    try:
        rounds = fields(data, ends - sizes, ends)
        parts = [(m[k == item], s[k == item], e[k == item]) for m, k, s, e in rounds]
        if parts:
            message, t_start, t_end = (np.concatenate(c) for c in zip(*parts, strict=True))
        else:
            message = t_start = t_end = np.zeros(0, np.int64)
        order = np.argsort(message, kind="stable")  # by message, then in message order
        t_start, t_end = t_start[order], t_end[order]
        inner = fields(data, t_start, t_end)
    except ValueError as e:
        raise ValueError(f"cannot decode foxglove.FrameTransforms messages: {e}") from e
    n = len(t_start)
    stamp, child, translation, rotation = (
        _values(inner, _LENGTH_DELIMITED | number << 3, n) for number in (1, 3, 4, 5)
    )
    codes = np.full(n, -1, np.int64)
    for code, frame in enumerate(frames):
        name = np.frombuffer(frame.encode(), np.uint8)
        same = np.flatnonzero((child[1] - child[0]) == len(name))
        if len(same) and len(name):
            equal = np.all(data[child[0][same, None] + np.arange(len(name))] == name, axis=1)
            codes[same[equal]] = code
        elif len(name) == 0:
            codes[same] = code
    return (
        _timestamps(_gather(data, *stamp), stamp[1] - stamp[0]),
        codes,
        _vectors(_gather(data, *translation), translation[1] - translation[0], 3),
        _vectors(_gather(data, *rotation), rotation[1] - rotation[0], 4),
    )


def gripper_states(
    joined: bytes, sizes: NDArray[np.int64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """knotlog.GripperState messages laid end to end (`sizes`: their lengths): closed and
    aperture (m), in order, decoded with numpy."""
    data = np.frombuffer(joined, np.uint8)
    ends = np.cumsum(sizes.astype(np.int64))
    n = len(sizes)
    try:
        rounds = fields(data, ends - sizes, ends)
    except ValueError as e:
        raise ValueError(f"cannot decode knotlog.GripperState messages: {e}") from e
    aperture = np.zeros(n)
    start, end = _values(rounds, 3 << 3 | 1, n)  # double aperture_m
    has = np.flatnonzero(end > start)
    if len(has):
        cells = data[start[has, None] + np.arange(8)]
        aperture[has] = np.ascontiguousarray(cells).view("<f8")[:, 0]
    closed = np.zeros(n, np.bool_)
    start, end = _values(rounds, 4 << 3, n)  # varint bool closed
    has = np.flatnonzero(end > start)
    if len(has):
        closed[has] = _varints(data, start[has])[0] != 0
    return closed, aperture


def _read_varint(data: bytes | memoryview, at: int) -> tuple[int, int]:
    value, shift = 0, 0
    while True:
        byte = data[at]
        value |= (byte & 0x7F) << shift
        at += 1
        if byte < 0x80:
            return value, at
        shift += 7


def cloud_size(payload: bytes | memoryview) -> int:
    """Number of points of a foxglove.PointCloud, from its stride and the length of its
    `data` field, without reading the data."""
    at, stride, size = 0, 0, 0
    while at < len(payload):
        key, at = _read_varint(payload, at)
        number, wire = key >> 3, key & 7
        if wire == 0:
            _, at = _read_varint(payload, at)
        elif wire == 1:
            at += 8
        elif wire == 5:
            if number == 4:  # point_stride, fixed32
                (stride,) = struct.unpack_from("<I", payload, at)
            at += 4
        elif wire == 2:
            length, at = _read_varint(payload, at)
            if number == 6:  # data
                size = length
            at += length
        else:
            raise ValueError(f"cannot decode foxglove.PointCloud: wire type {wire}")
    if at != len(payload):
        raise ValueError("cannot decode foxglove.PointCloud: truncated field")
    return size // stride if stride else 0


def cloud_points(payload: bytes) -> NDArray[np.float32]:
    """The (n, 3) float32 points of a foxglove.PointCloud with x, y, z fields."""
    cloud = PointCloud.FromString(payload)
    offsets = {f.name: (f.offset, f.type) for f in cloud.fields}
    if [offsets.get(axis) for axis in "xyz"] != [
        (4 * i, PackedElementField.FLOAT32) for i in range(3)
    ]:
        raise ValueError("scene cloud without float32 x, y, z at offsets 0, 4, 8")
    stride = cloud.point_stride
    rows = np.frombuffer(cloud.data, np.uint8).reshape(-1, stride)[:, :12]
    return np.ascontiguousarray(rows).view("<f4").reshape(-1, 3)
