"""The indexer's bulk decoders read what protobuf reads, edge cases included."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from knotlog.schemas import decode
from knotlog.schemas.generated.knotlog.gripper_state_pb2 import GripperState


def _joined(payloads: list[bytes]) -> tuple[bytes, np.ndarray]:
    return b"".join(payloads), np.array([len(p) for p in payloads], np.int64)


def test_transforms_match_protobuf() -> None:
    rng = np.random.default_rng(0)
    messages = []
    for i in range(60):
        message = FrameTransforms()
        for _ in range(i % 3):  # none, one or two transforms
            t = message.transforms.add(parent_frame_id="world")
            t.child_frame_id = str(rng.choice(["left_tool", "right_tool", "other", ""]))
            t.timestamp.seconds, t.timestamp.nanos = int(rng.integers(0, 10**6)), i * 7919
            values = rng.normal(size=7) * (rng.random(7) > 0.3)  # some exactly 0: left out
            t.translation.x, t.translation.y, t.translation.z = values[:3]
            t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = values[3:]
        messages.append(message)
    times, codes, xyz, quat = decode.transforms(
        *_joined([m.SerializeToString() for m in messages]), ["left_tool", "right_tool"]
    )
    flat: list[FrameTransform] = [t for m in messages for t in m.transforms]
    frames = {"left_tool": 0, "right_tool": 1}
    assert times.tolist() == [t.timestamp.ToNanoseconds() for t in flat]
    assert codes.tolist() == [frames.get(t.child_frame_id, -1) for t in flat]
    assert xyz.tolist() == [[t.translation.x, t.translation.y, t.translation.z] for t in flat]
    assert quat.tolist() == [[t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w] for t in flat]


def test_gripper_states_match_protobuf() -> None:
    states = [
        GripperState(gripper="left", aperture_m=0.01 * i, closed=i % 2 == 1, held_links=[i, 3])
        for i in range(9)
    ]
    payloads = [s.SerializeToString() for s in states]
    payloads[4] = payloads[4] + GripperState(aperture_m=0.5).SerializeToString()  # last wins
    closed, aperture = decode.gripper_states(*_joined(payloads))
    parsed = [GripperState.FromString(p) for p in payloads]
    assert closed.tolist() == [s.closed for s in parsed]
    assert aperture.tolist() == [s.aperture_m for s in parsed]


def test_truncated_messages_are_errors() -> None:
    payload = GripperState(gripper="left", aperture_m=0.02).SerializeToString()
    with pytest.raises(ValueError, match="GripperState"):
        decode.gripper_states(*_joined([payload[:-3]]))
    message = FrameTransforms(transforms=[FrameTransform(child_frame_id="left_tool")])
    with pytest.raises(ValueError, match="FrameTransforms"):
        decode.transforms(*_joined([message.SerializeToString()[:-2]]), ["left_tool"])


def test_transforms_match_protobuf_on_awkward_values() -> None:
    """Frame names near the wanted ones (one byte off, a prefix, longer), varints of every
    length (1 to 10 bytes: negative seconds), empty and missing sub-messages."""
    rng = np.random.default_rng(3)
    names = ["", "a", "abc", "gripper", "gripper_", "gripper_left", "gripper_lefx"]
    names += ["xripper_left", "gripper_right", "gripper_left_and_more_x", "gripper_left2"]
    wanted = ["gripper_left", "gripper_right", "abc", "gripper_left_and_more_x", ""]
    messages = []
    for _ in range(200):
        message = FrameTransforms()
        for _ in range(int(rng.integers(0, 4))):
            t = message.transforms.add(child_frame_id=str(rng.choice(names)))
            if rng.random() < 0.8:
                t.parent_frame_id = "world"
            t.timestamp.seconds = int(rng.choice([0, 1, 300, 2**20, 2**33, -5, -(2**30)]))
            t.timestamp.nanos = int(rng.choice([0, 1, 127, 128, 16_666_667, 999_999_999]))
            values = rng.normal(size=7) * (rng.random(7) > 0.3)
            if rng.random() < 0.9:
                t.translation.x, t.translation.y, t.translation.z = values[:3]
            if rng.random() < 0.9:
                t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = values[3:]
        messages.append(message)
    times, codes, xyz, quat = decode.transforms(
        *_joined([m.SerializeToString() for m in messages]), wanted
    )
    flat: list[FrameTransform] = [t for m in messages for t in m.transforms]
    frames = {name: i for i, name in enumerate(wanted)}
    assert len(flat) > 100
    assert times.tolist() == [t.timestamp.seconds * 10**9 + t.timestamp.nanos for t in flat]
    assert codes.tolist() == [frames.get(t.child_frame_id, -1) for t in flat]
    assert xyz.tolist() == [[t.translation.x, t.translation.y, t.translation.z] for t in flat]
    assert quat.tolist() == [[t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w] for t in flat]


def test_fields_of_any_number_and_wire_type() -> None:
    """Keys of one and two bytes (field numbers up to 2047), every valid wire type, and the
    invalid ones refused."""
    message = (
        b"\x08\x96\x01"  # 1: varint 150
        b"\x11"
        + bytes(8)  # 2: fixed64
        + b"\x1a\x03abc"  # 3: length-delimited
        + b"\x25"
        + bytes(4)  # 4: fixed32
        + b"\x80\x01\x05"  # 16: varint 5 (a two-byte key)
        + b"\xfa\x7f\x01z"  # 2047: length-delimited (a two-byte key)
    )
    data = np.frombuffer(message * 2, np.uint8)
    starts = np.array([0, len(message)], np.int64)
    rounds = decode.fields(data, starts, starts + len(message))
    keys = [int(k[0] >> 3) for _, k, _, _ in rounds]
    assert keys == [1, 2, 3, 4, 16, 2047]
    _, _, start, end = rounds[2]
    assert bytes(data[start[1] : end[1]]) == b"abc"
    for bad in (b"\x00\x01", b"\x0b", b"\x0e" + bytes(8), b"\x83\x01"):  # 0, group, 6, group
        with pytest.raises(ValueError, match="wire type or field number"):
            decode.fields(np.frombuffer(bad, np.uint8), np.array([0]), np.array([len(bad)]))
