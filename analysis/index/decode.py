"""Protobuf decoding in bulk, for the indexer's hot path.

Decoding thousands of small messages one `FromString` and a dozen attribute reads at a
time costs more than everything else the indexer does, so the many messages of a topic
are decoded at once: their payloads are wrapped as the items of one repeated field and
parsed in a single call, into *flat* views of the real schemas (same field numbers, with
sub-messages read as bytes), and the poses' doubles are read from those bytes with numpy.
Point-cloud payloads are never parsed: `cloud_size` walks a cloud's top-level fields and
skips its `data` by length.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError
from numpy.typing import NDArray

_T = descriptor_pb2.FieldDescriptorProto
_FLAT_MESSAGES: dict[str, list[tuple[str, int, int, int, str]]] = {
    # name: [(field, number, label, type, message type)]
    "Vec4": [(n, i + 1, _T.LABEL_OPTIONAL, _T.TYPE_DOUBLE, "") for i, n in enumerate("xyzw")],
    "FlatTransform": [
        ("timestamp", 1, _T.LABEL_OPTIONAL, _T.TYPE_BYTES, ""),
        ("parent_frame_id", 2, _T.LABEL_OPTIONAL, _T.TYPE_STRING, ""),
        ("child_frame_id", 3, _T.LABEL_OPTIONAL, _T.TYPE_STRING, ""),
        ("translation", 4, _T.LABEL_OPTIONAL, _T.TYPE_BYTES, ""),
        ("rotation", 5, _T.LABEL_OPTIONAL, _T.TYPE_BYTES, ""),
    ],
    "FlatTransforms": [("transforms", 1, _T.LABEL_REPEATED, _T.TYPE_MESSAGE, "FlatTransform")],
    "FlatGripperState": [
        ("timestamp", 1, _T.LABEL_OPTIONAL, _T.TYPE_BYTES, ""),
        ("gripper", 2, _T.LABEL_OPTIONAL, _T.TYPE_STRING, ""),
        ("aperture_m", 3, _T.LABEL_OPTIONAL, _T.TYPE_DOUBLE, ""),
        ("closed", 4, _T.LABEL_OPTIONAL, _T.TYPE_BOOL, ""),
        ("held_links", 5, _T.LABEL_REPEATED, _T.TYPE_UINT32, ""),
    ],
    "GripperStateBatch": [("items", 1, _T.LABEL_REPEATED, _T.TYPE_MESSAGE, "FlatGripperState")],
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


def vectors(blobs: Sequence[bytes], n: int) -> NDArray[np.float64]:
    """(len(blobs), n) doubles from encoded Vector3 (n=3) or Quaternion (n=4) messages.

    Every field of these is a double (wire type 1: a key byte, then 8 bytes), so an
    encoding is a run of 9-byte cells, whichever fields proto3 left out (those that are
    exactly 0): numpy reads them all at once. Anything else is parsed one by one."""
    out = np.zeros((len(blobs), n))
    lengths = np.fromiter(map(len, blobs), np.int64, len(blobs))
    cells = np.frombuffer(b"".join(blobs), np.uint8)
    if len(cells) % 9 == 0 and not np.any(lengths % 9):
        cells = cells.reshape(-1, 9)
        keys = cells[:, 0].astype(np.int64)
        field = (keys >> 3) - 1
        if np.all((keys & 7) == 1) and np.all((field >= 0) & (field < n)):
            rows = np.repeat(np.arange(len(blobs)), lengths // 9)
            out[rows, field] = np.ascontiguousarray(cells[:, 1:]).view("<f8")[:, 0]
            return out
    for i, blob in enumerate(blobs):
        vec = _parse("Vec4", blob)
        out[i] = (vec.x, vec.y, vec.z, vec.w)[:n]
    return out


def timestamps(blobs: Sequence[bytes]) -> NDArray[np.int64]:
    """Nanoseconds of encoded google.protobuf.Timestamp messages (seconds = 1, nanos = 2,
    both varints), decoded together with numpy: the bytes are split into varints at their
    last bytes (< 0x80), which alternate key, value within each message."""
    lengths = np.fromiter(map(len, blobs), np.int64, len(blobs))
    data = np.frombuffer(b"".join(blobs), np.uint8).astype(np.int64)
    out = np.zeros(len(blobs), np.int64)
    if not len(data):
        return out
    last = data < 0x80
    token = np.concatenate([[0], np.cumsum(last)[:-1]])  # varint number of each byte
    first = np.concatenate([[True], last[:-1]])
    shift = np.arange(len(data)) - np.maximum.accumulate(np.where(first, np.arange(len(data)), 0))
    values = np.zeros(int(token[-1]) + 1, np.int64)
    np.add.at(values, token, (data & 0x7F) << (7 * shift))
    message = np.repeat(np.arange(len(blobs)), lengths)[np.flatnonzero(first)]
    if not (last[-1] and np.all(lengths[lengths > 0] >= 2)):
        raise ValueError("cannot decode google.protobuf.Timestamp: truncated varint")
    keys, vals, owner = values[0::2], values[1::2], message[0::2]
    paired = len(keys) == len(vals) and np.all(owner == message[1::2])
    if not paired or np.any((keys != 8) & (keys != 16)):
        raise ValueError("cannot decode google.protobuf.Timestamp: unexpected fields")
    np.add.at(out, owner, np.where(keys == 8, vals * 1_000_000_000, vals))
    return out


def transforms(
    joined: bytes, frames: Sequence[str]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """foxglove.FrameTransforms messages laid end to end (so, one message holding all their
    transforms): per transform, its timestamp (ns), the index of its child frame in
    `frames` (-1: another), its translation (n, 3) and its rotation xyzw (n, 4)."""
    flat = _parse("FlatTransforms", joined).transforms
    names = pa.array([t.child_frame_id for t in flat], pa.string())
    codes = pc.index_in(names, value_set=pa.array(list(frames), pa.string()))
    return (
        timestamps([t.timestamp for t in flat]),
        codes.fill_null(-1).to_numpy(zero_copy_only=False).astype(np.int64),
        vectors([t.translation for t in flat], 3),
        vectors([t.rotation for t in flat], 4),
    )


def gripper_states(batch: bytes) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """knotlog.GripperState messages as the items of a repeated field 1 (`Spans.joined`
    with `as_items`): closed and aperture (m), in order."""
    items = _parse("GripperStateBatch", batch).items
    closed = np.array([s.closed for s in items], np.bool_)
    aperture = np.array([s.aperture_m for s in items], np.float64)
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
