"""Protobuf decoding in bulk, for the indexer's hot path.

Decoding thousands of small messages one `FromString` and a few attribute reads at a
time costs more than everything else the indexer does, so the many messages of a topic
are decoded at once with numpy, where they lie (a file's chunks decompressed end to end,
and each message's [start, end) in it): `fields` walks the top-level fields of every
message in lockstep (round k: the k-th field of each), which gives the transforms inside
FrameTransforms, then each transform's timestamp, child frame, translation and rotation,
and a GripperState's aperture and closed flag. Fixed-size values are read in place
through `unaligned` views (a double or a 64-bit word starting at any byte), varints of up
to 8 bytes from such words with bit arithmetic, so no payload is copied. Point clouds are
read in `knotlog.schemas.clouds`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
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


def unaligned(data: NDArray[np.uint8], dtype: str) -> NDArray[Any]:
    """A view of `data` with a value of `dtype` starting at every byte: `view[i]` is the
    value in bytes i, i + 1, ... (indexing it copies those bytes, wherever they lie)."""
    size = np.dtype(dtype).itemsize
    view: NDArray[Any] = np.ndarray((max(len(data) - size + 1, 0),), dtype, data, 0, (1,))
    return view


def _vectors_at(
    data: NDArray[np.uint8],
    starts: NDArray[np.int64],
    ends: NDArray[np.int64],
    n: NDArray[np.int64],
) -> NDArray[np.float64]:
    """(len(starts), 4) doubles from the Vector3 (n=3: x, y, z, then 0) or Quaternion
    (n=4) messages at [starts, ends) of `data`.

    Every field of these is a double (wire type 1: a key byte, then 8 bytes), so an
    encoding is a run of 9-byte cells, whichever fields proto3 left out (those that are
    exactly 0): numpy reads them all at once. Anything else is parsed one by one."""
    lengths = ends - starts
    out = np.zeros((len(lengths), 4))
    cells = lengths // 9
    if not (lengths - 9 * cells).any():
        row = np.repeat(np.arange(len(lengths)), cells)
        before = np.cumsum(cells) - cells
        cell = starts[row] + 9 * (np.arange(len(row)) - before[row])
        keys = data[cell]
        field = (keys >> 3).astype(np.int64) - 1
        if ((keys & 7) == 1).all() and ((field >= 0) & (field < n[row])).all():
            out.ravel()[4 * row + field] = unaligned(data, "<f8")[cell + 1]  # a view: in place
            return out
    for i, (a, b, k) in enumerate(zip(starts.tolist(), ends.tolist(), n.tolist(), strict=True)):
        vec = _parse("Vec4", data[a:b].tobytes())
        out[i, :k] = (vec.x, vec.y, vec.z, vec.w)[:k]
    return out


def _timestamps_at(
    data: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Nanoseconds of the google.protobuf.Timestamp messages at [starts, ends) of `data`
    (seconds = 1, nanos = 2, both varints; the last of a field counts, as in protobuf)."""
    seconds, nanos = np.zeros(len(starts), np.int64), np.zeros(len(starts), np.int64)
    at, live = starts.copy(), (starts < ends).nonzero()[0]
    while len(live):  # a field of every message a round: a key, then a varint value
        key, after = _varints(data, at[live])
        if ((key != 8) & (key != 16)).any():
            raise ValueError("cannot decode google.protobuf.Timestamp: unexpected fields")
        value, after = _varints(data, after)
        live_ends = ends[live]
        if (after > live_ends).any():
            raise ValueError("cannot decode google.protobuf.Timestamp: truncated field")
        is_seconds = key == 8
        seconds[live[is_seconds]] = value[is_seconds]
        nanos[live[~is_seconds]] = value[~is_seconds]
        at[live] = after
        live = live[after < live_ends]
    return seconds * 1_000_000_000 + nanos


_LENGTH_DELIMITED = 2  # wire type
_BAD_WIRE = np.array([False, False, False, True, True, False, True, True])  # 3, 4: groups
_FIXED_SIZE = np.array([0, 8, 0, 0, 0, 4, 0, 0], np.int64)  # value bytes of wire types 1, 5
# one-byte keys (< 0x80) that are not a field: number 0, or a group's or an unknown wire type
_BAD_KEY = np.array([key < 8 or bool(_BAD_WIRE[key & 7]) for key in range(0x80)])
Fields = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]


def _varints(data: NDArray[np.uint8], at: NDArray[np.int64]) -> tuple[NDArray[np.int64], ...]:
    """The varints starting at offsets `at` of `data`, read together: values, offsets after."""
    try:
        first = data[at]  # offsets are never negative: past the end is an IndexError
    except IndexError:
        raise ValueError("truncated varint") from None
    value, after = first.astype(np.int64), at + 1
    live = (first >= 0x80).nonzero()[0]
    if not len(live):  # the common case: one byte each
        return value, after
    in_words = at[live] + 8 <= len(data)
    if in_words.all():
        short = _short_varints(data, at[live], value, after, live)
        live = live[~short]
    else:
        short = _short_varints(data, at[live[in_words]], value, after, live[in_words])
        live = np.concatenate([live[in_words][~short], live[~in_words]])
    if len(live):
        _long_varints(data, at, value, after, live)
    return value, after


_HIGH_BITS = 0x8080808080808080
_LOW_BITS = 0x7F7F7F7F7F7F7F7F


def _short_varints(
    data: NDArray[np.uint8],
    at: NDArray[np.int64],
    value: NDArray[np.int64],
    after: NDArray[np.int64],
    live: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """Varints of at most 8 bytes at `at` (with 8 bytes of `data` there), read from the
    8-byte words there with bit arithmetic, into value[live] and after[live]; True where
    one was (False: longer)."""
    word = unaligned(data, "<u8")[at]
    last = ~word & np.uint64(_HIGH_BITS)  # the high bit of the bytes that end a varint
    lowest = last & (~last + np.uint64(1))  # of the first of them
    ends: NDArray[np.bool_] = lowest != 0
    mask = (lowest << np.uint64(1)) - np.uint64(1)  # its bytes and those before it
    bits = word & mask & np.uint64(_LOW_BITS)
    bits = (bits & np.uint64(0x007F007F007F007F)) | (
        (bits >> np.uint64(1)) & np.uint64(0x3F803F803F803F80)
    )
    bits = (bits & np.uint64(0x00003FFF00003FFF)) | (
        (bits >> np.uint64(2)) & np.uint64(0x0FFFC0000FFFC000)
    )
    bits = (bits & np.uint64(0x000000000FFFFFFF)) | (
        (bits >> np.uint64(4)) & np.uint64(0x00FFFFFFF0000000)
    )
    mine = live[ends]
    value[mine] = bits[ends].view(np.int64)
    after[mine] = at[ends] + np.bitwise_count(word[ends] & mask[ends] & np.uint64(_HIGH_BITS)) + 1
    return ends


def _long_varints(
    data: NDArray[np.uint8],
    at: NDArray[np.int64],
    value: NDArray[np.int64],
    after: NDArray[np.int64],
    live: NDArray[np.int64],
) -> None:
    """The varints at at[live], byte by byte (any length up to 10 bytes)."""
    value[live] = data[at[live]] & 0x7F
    for j in range(1, 10):
        if not len(live):
            return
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


def fields(
    data: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64]
) -> list[Fields]:
    """The top-level fields of the messages at [starts, ends) of `data`, walked in lockstep:
    round k holds the k-th field of every message that has one, as the indices of their
    messages, their keys (field number << 3 | wire type) and their values' [start, end)
    (a varint's or a fixed value's bytes, or a length-delimited field's payload)."""
    rounds: list[Fields] = []
    live = (starts < ends).nonzero()[0]
    at, live_ends = starts[live], ends[live]
    while len(live):
        key, after = _varints(data, at)
        wire = key & 7
        small = key.max() < 0x80  # one-byte keys: one look-up says whether they are fields
        if _BAD_KEY[key].any() if small else _BAD_WIRE[wire].any() or (key < 8).any():
            raise ValueError("unexpected wire type or field number")
        kind = int(wire[0])
        if (wire == kind).all():  # one wire type this round: the common case
            if kind == _LENGTH_DELIMITED:
                length, value_start = _varints(data, after)
                value_end = value_start + length
            else:
                value_start = after
                value_end = _varints(data, after)[1] if kind == 0 else after + _FIXED_SIZE[kind]
        else:
            value_start, value_end = after, after + _FIXED_SIZE[wire]
            varint, nested = wire == 0, wire == _LENGTH_DELIMITED
            if varint.any():
                value_end[varint] = _varints(data, after[varint])[1]
            if nested.any():
                value_start = after.copy()
                length, value_start[nested] = _varints(data, after[nested])
                value_end[nested] = value_start[nested] + length
        if (value_end > live_ends).any():
            raise ValueError("truncated field")
        if (value_end < value_start).any():  # a length of 2**63 or more, read as negative,
            raise ValueError("field length out of range")  # would walk back: forever
        rounds.append((live, key, value_start, value_end))
        more = value_end < live_ends
        live, at, live_ends = live[more], value_end[more], live_ends[more]
    return rounds


def _values(
    rounds: list[Fields], wanted: Sequence[int], n: int
) -> list[tuple[NDArray[np.int64], NDArray[np.int64]]]:
    """For each key in `wanted`: [start, end) of each message's (of n) field of that key
    (its last, as protobuf reads a scalar), empty where it has none."""
    out = [(np.zeros(n, np.int64), np.zeros(n, np.int64)) for _ in wanted]
    if not rounds:
        return out
    # Round after round: a message's later fields come later, and the last one assigned wins.
    message, keys, start, end = (np.concatenate(c) for c in zip(*rounds, strict=True))
    for key, (starts, ends) in zip(wanted, out, strict=True):
        mine = (keys == key).nonzero()[0]
        starts[message[mine]], ends[message[mine]] = start[mine], end[mine]
    return out


def transforms(
    joined: bytes, sizes: NDArray[np.int64], frames: Sequence[str]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """foxglove.FrameTransforms messages laid end to end (`sizes`: their lengths): per
    transform, in order, its timestamp (ns), the index of its child frame in `frames`
    (-1: another), its translation (n, 3) and its rotation xyzw (n, 4). Decoded with numpy,
    a field of every message at a time."""
    ends = np.cumsum(sizes.astype(np.int64))
    return transforms_at(np.frombuffer(joined, np.uint8), ends - sizes, ends, frames)


def transforms_at(
    data: NDArray[np.uint8],
    starts: NDArray[np.int64],
    ends: NDArray[np.int64],
    frames: Sequence[str],
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """`transforms` of the foxglove.FrameTransforms messages at [starts, ends) of `data`."""
    item = _LENGTH_DELIMITED | 1 << 3  # FrameTransforms.transforms (repeated)
    try:
        rounds = fields(data, starts, ends)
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
    stamp, child, translation, rotation = _values(
        inner, [_LENGTH_DELIMITED | number << 3 for number in (1, 3, 4, 5)], n
    )
    codes = np.full(n, -1, np.int64)
    for code, frame in enumerate(frames):
        name = np.frombuffer(frame.encode(), np.uint8)
        same = ((child[1] - child[0]) == len(name)).nonzero()[0]
        if len(same) and len(name):
            codes[same[_equal(data, child[0][same], frame.encode())]] = code
        elif len(name) == 0:
            codes[same] = code
    try:
        times = _timestamps_at(data, *stamp)
    except ValueError as e:
        raise ValueError(f"cannot decode foxglove.FrameTransforms messages: {e}") from e
    both = _vectors_at(  # translations (3 fields), then rotations (4), in one go
        data,
        np.concatenate([translation[0], rotation[0]]),
        np.concatenate([translation[1], rotation[1]]),
        np.repeat(np.array([3, 4]), n),
    )
    return times, codes, both[:n, :3], both[n:]


def _equal(data: NDArray[np.uint8], starts: NDArray[np.int64], text: bytes) -> NDArray[np.bool_]:
    """Whether the bytes at each of `starts` are `text` (there are len(text) of them)."""
    n = len(text)
    if 8 <= n <= 16 and len(starts) and starts.max() + n <= len(data):
        words = unaligned(data, "<u8")  # the first 8 and the last 8 bytes: all of them
        head, tail = (np.frombuffer(text[i : i + 8], "<u8")[0] for i in (0, n - 8))
        equal: NDArray[np.bool_] = (words[starts] == head) & (words[starts + n - 8] == tail)
        return equal
    name = np.frombuffer(text, np.uint8)
    same: NDArray[np.bool_] = np.all(data[starts[:, None] + np.arange(n)] == name, axis=1)
    return same


def gripper_states(
    joined: bytes, sizes: NDArray[np.int64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """knotlog.GripperState messages laid end to end (`sizes`: their lengths): closed and
    aperture (m), in order, decoded with numpy."""
    ends = np.cumsum(sizes.astype(np.int64))
    return gripper_states_at(np.frombuffer(joined, np.uint8), ends - sizes, ends)


def gripper_states_at(
    data: NDArray[np.uint8], starts: NDArray[np.int64], ends: NDArray[np.int64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """`gripper_states` of the knotlog.GripperState messages at [starts, ends) of `data`."""
    n = len(starts)
    try:
        rounds = fields(data, starts, ends)
    except ValueError as e:
        raise ValueError(f"cannot decode knotlog.GripperState messages: {e}") from e
    aperture = np.zeros(n)
    # double aperture_m, varint bool closed
    (start, end), (closed_start, closed_end) = _values(rounds, [3 << 3 | 1, 4 << 3], n)
    has = (end > start).nonzero()[0]
    if len(has):
        aperture[has] = unaligned(data, "<f8")[start[has]]
    closed = np.zeros(n, np.bool_)
    has = (closed_end > closed_start).nonzero()[0]
    if len(has):
        closed[has] = _varints(data, closed_start[has])[0] != 0
    return closed, aperture
