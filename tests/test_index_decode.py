"""The indexer's bulk decoders read what protobuf reads, edge cases included."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from analysis.index import decode
from schemas.generated.knotlog.gripper_state_pb2 import GripperState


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
