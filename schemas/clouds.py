"""The points of a foxglove.PointCloud: their number without reading them (`cloud_size`,
for the index's step rows), a scene cloud's float32 points (`cloud_points`, as the index
stores them and the features take them), and any cloud's x, y, z as float64 (`points`,
the rope's links in review)."""

from __future__ import annotations

import struct

import numpy as np
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from numpy.typing import NDArray

_FLOATS = {PackedElementField.FLOAT32: "<f4", PackedElementField.FLOAT64: "<f8"}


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
    try:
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
    except (IndexError, struct.error):  # a varint or a fixed32 cut short
        at = len(payload) + 1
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


def points(payload: bytes) -> NDArray[np.float64]:
    """x, y, z of a foxglove.PointCloud of float32 or float64 fields, as float64."""
    cloud = PointCloud.FromString(payload)
    layout = {f.name: (f.offset, _FLOATS[f.type]) for f in cloud.fields if f.type in _FLOATS}
    if any(axis not in layout for axis in "xyz"):
        raise ValueError("point cloud without float x, y, z fields")
    stride = cloud.point_stride
    rows = np.frombuffer(cloud.data, np.uint8).reshape(-1, stride)
    out = np.empty((len(rows), 3))
    for i, axis in enumerate("xyz"):
        offset, kind = layout[axis]
        size = np.dtype(kind).itemsize
        out[:, i] = np.ascontiguousarray(rows[:, offset : offset + size]).view(kind)[:, 0]
    return out
