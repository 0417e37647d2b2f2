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
    "TransformsBatch": [("items", 1, _T.LABEL_REPEATED, _T.TYPE_MESSAGE, "FlatTransforms")],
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


def _varint(value: int) -> bytes:
    out = bytearray()
    while value >= 0x80:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


_ITEM_PREFIX = [b"\x0a" + _varint(n) for n in range(1 << 14)]  # field 1, length n


def _batch(payloads: Sequence[bytes]) -> bytes:
    """The payloads as the items of a repeated message field number 1."""
    prefix, parts = _ITEM_PREFIX, []
    for payload in payloads:
        n = len(payload)
        parts.append(prefix[n] if n < len(prefix) else b"\x0a" + _varint(n))
        parts.append(payload)
    return b"".join(parts)


def _parse(name: str, data: bytes) -> Any:
    try:
        return _CLASSES[name].FromString(data)
    except DecodeError as e:
        raise ValueError(f"cannot decode {name} messages: {e}") from e


def vectors(blobs: Sequence[bytes], n: int) -> NDArray[np.float64]:
    """(len(blobs), n) doubles from encoded Vector3 (n=3) or Quaternion (n=4) messages.

    Fully encoded ones (every field present, in order: 9 bytes a field) are read with
    numpy; the rest (proto3 leaves out fields that are exactly 0) are parsed one by one."""
    out = np.zeros((len(blobs), n))
    full = 9 * n
    lengths = np.fromiter(map(len, blobs), np.int64, len(blobs))
    good = np.flatnonzero(lengths == full)
    if len(good):
        raw = np.frombuffer(b"".join(blobs[i] for i in good.tolist()), np.uint8).reshape(-1, full)
        tags = raw[:, 0::9]
        ok = np.all(tags == (np.arange(1, n + 1) << 3 | 1), axis=1)
        cells = raw.reshape(-1, n, 9)[:, :, 1:]
        out[good[ok]] = np.ascontiguousarray(cells[ok]).view("<f8")[:, :, 0]
        good = good[ok]
    rest = np.setdiff1d(np.arange(len(blobs)), good, assume_unique=True)
    for i in rest.tolist():
        vec = _parse("Vec4", blobs[i])
        out[i] = (vec.x, vec.y, vec.z, vec.w)[:n]
    return out


def transforms(
    payloads: Sequence[bytes], times: NDArray[np.int64]
) -> tuple[NDArray[np.int64], list[str], NDArray[np.float64], NDArray[np.float64]]:
    """foxglove.FrameTransforms messages logged at `times`: per transform, its message's
    log time, its child frame, translation (n, 3) and rotation xyzw (n, 4)."""
    items = _parse("TransformsBatch", _batch(payloads)).items
    counts = np.fromiter((len(item.transforms) for item in items), np.int64, len(items))
    flat = [t for item in items for t in item.transforms]
    return (
        np.repeat(times, counts),
        [t.child_frame_id for t in flat],
        vectors([t.translation for t in flat], 3),
        vectors([t.rotation for t in flat], 4),
    )


def gripper_states(payloads: Sequence[bytes]) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """knotlog.GripperState messages: closed and aperture (m), in order."""
    items = _parse("GripperStateBatch", _batch(payloads)).items
    closed = np.fromiter((s.closed for s in items), np.bool_, len(items))
    aperture = np.fromiter((s.aperture_m for s in items), np.float64, len(items))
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
