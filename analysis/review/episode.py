"""One episode file read into columns for review: the rope's link centres over time, each
gripper's pose and jaws over time, each step's scene cloud and result.

Files are read with the index's own MCAP reader (`knotlog.analysis.index.mcapfile`): a complete
file through its summary, with every CRC checked; a file cut short record by record up to
its last complete record, as `NonSeekingReader` does before it raises at the torn tail.
Only steps whose `/step/result` was written count as complete; the samples of a step in
progress when the file was cut are dropped, and `Episode.loss` says what was lost.
"""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from numpy.typing import NDArray

from knotlog.analysis.index import decode, recovery
from knotlog.analysis.index.errors import DamagedFileError
from knotlog.analysis.index.mcapfile import McapFile
from knotlog.core.errors import KnotlogError
from knotlog.schemas import topics
from knotlog.schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

GRIPPERS = tuple(topics.GRIPPER_FRAMES)  # ("left", "right")
_WANTED = (
    topics.STEP_RESULT,
    topics.EPISODE_INFO,
    topics.SCENE_POINTS,
    topics.GRIPPER_TRANSFORMS,
    topics.ROPE_LINKS,
    *topics.GRIPPER_STATES.values(),
)


@dataclass(frozen=True)
class GripperTrack:
    times: NDArray[np.int64]  # ns
    position: NDArray[np.float64]  # (n, 3), tool frame in the world frame
    quaternion: NDArray[np.float64]  # (n, 4), xyzw
    closed: NDArray[np.bool_]
    aperture: NDArray[np.float64]  # m


@dataclass(frozen=True)
class Episode:
    path: Path
    seed: int
    content_hash: str  # SHA-256 of the file
    steps: list[StepResult]  # the complete steps, in order
    rope_times: NDArray[np.int64]
    rope: NDArray[np.float64]  # (n, links, 3)
    grippers: dict[str, GripperTrack]
    clouds: dict[int, tuple[int, NDArray[np.float32]]]  # step index -> (time ns, points)
    camera: dict[str, object] = field(default_factory=dict)  # metadata: pose, intrinsics
    loss: str | None = None  # what a damaged file lost, one line; None when complete


def _points(payload: bytes) -> NDArray[np.float64]:
    """x, y, z of a foxglove.PointCloud of float32 or float64 fields, as float64."""
    cloud = PointCloud.FromString(payload)
    types = {PackedElementField.FLOAT32: "<f4", PackedElementField.FLOAT64: "<f8"}
    layout = {f.name: (f.offset, types[f.type]) for f in cloud.fields if f.type in types}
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


def _step_of(steps: list[StepResult], times: NDArray[np.int64]) -> NDArray[np.int64]:
    """Index into `steps` of the step each time falls in ([start, end]), or -1."""
    starts = np.array([s.start_time_ns for s in steps], np.int64)
    ends = np.array([s.end_time_ns for s in steps], np.int64)
    k = np.searchsorted(starts, times, side="right") - 1
    inside = k >= 0
    inside[inside] = times[inside] <= ends[k[inside]]
    return np.where(inside, k, -1)


def load(path: Path) -> Episode:
    """The complete part of an episode file; `KnotlogError` (one line) when it has none."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise KnotlogError(f"{path}: cannot open: {e.strerror or e}") from e
    try:
        file = McapFile.parse(data)
        return _episode(path, data, file)
    except DamagedFileError as e:
        raise KnotlogError(f"{path}: {e.message}") from e
    except ValueError as e:  # protobuf's DecodeError included
        raise KnotlogError(f"{path}: undecodable message ({e})") from e


def _episode(path: Path, data: bytes, file: McapFile) -> Episode:
    meta = file.metadata.get(topics.METADATA_NAME)
    by_topic = {c.topic: c for c in file.channels.values()}
    if meta is None or topics.STEP_RESULT.name not in by_topic:
        if not file.complete and not file.chunks:
            raise DamagedFileError("truncated", "cut short before its first complete chunk")
        raise DamagedFileError("not_knotlog", "an MCAP file that is not a knotlog episode")
    column = _Columns(file, {t.name: by_topic[t.name].id for t in _WANTED if t.name in by_topic})
    steps = sorted(
        (StepResult.FromString(p) for p in column(topics.STEP_RESULT)[1]), key=lambda s: s.index
    )
    infos = [EpisodeInfo.FromString(p) for p in column(topics.EPISODE_INFO)[1]]
    if not steps:
        raise DamagedFileError("truncated", "no complete step to show")
    dropped = 0
    rope_times, rope_payloads = column(topics.ROPE_LINKS)
    keep = np.flatnonzero(_step_of(steps, rope_times) >= 0)
    dropped += len(rope_times) - len(keep)
    rope = np.stack([_points(rope_payloads[i]) for i in keep.tolist()]) if len(keep) else None
    n_links = rope.shape[1] if rope is not None else 0
    grippers, lost = _grippers(steps, column)
    dropped += lost
    clouds: dict[int, tuple[int, NDArray[np.float32]]] = {}
    scene_times, scene_payloads = column(topics.SCENE_POINTS)
    for k, t, payload in zip(
        _step_of(steps, scene_times), scene_times, scene_payloads, strict=True
    ):
        if k >= 0:
            clouds[steps[k].index] = (int(t), decode.cloud_points(payload))
    camera: dict[str, object] = {}
    for key in ("camera_pose", "camera_intrinsics"):
        if meta.get(key):
            camera[key] = json.loads(meta[key])
    seed = int(meta["seed"]) if meta.get("seed", "").isdigit() else -1
    loss = None
    if not file.complete:
        loss = recovery.loss(
            path.name,
            n_steps=len(steps),
            last_step=steps[-1].index,
            last_end_ns=steps[-1].end_time_ns,
            recorded_steps=infos[-1].steps if infos else None,
            using="showing",
            dropped=dropped,
        )
    return Episode(
        path=path,
        seed=seed,
        content_hash=hashlib.sha256(data).hexdigest(),
        steps=steps,
        rope_times=rope_times[keep],
        rope=rope if rope is not None else np.zeros((0, n_links, 3)),
        grippers=grippers,
        clouds=clouds,
        camera=camera,
        loss=loss,
    )


class _Columns:
    """The messages of the wanted topics, by topic: log times and payloads, in time order."""

    def __init__(self, file: McapFile, ids: dict[str, int]) -> None:
        self._times: dict[str, list[int]] = defaultdict(list)
        self._payloads: dict[str, list[bytes]] = defaultdict(list)
        names = {channel_id: name for name, channel_id in ids.items()}
        for ref in file.chunks:
            records = file.read_chunk(ref)
            for channel_id, spans in file.spans(ref, records, set(ids.values())).items():
                if channel_id in names:
                    self._times[names[channel_id]].extend(spans.times.tolist())
                    self._payloads[names[channel_id]].extend(spans.payloads(records))

    def __call__(self, topic: topics.Topic) -> tuple[NDArray[np.int64], list[bytes]]:
        stamps = np.array(self._times[topic.name], np.int64)
        order = np.argsort(stamps, kind="stable")
        return stamps[order], [self._payloads[topic.name][i] for i in order.tolist()]


def _grippers(steps: list[StepResult], column: _Columns) -> tuple[dict[str, GripperTrack], int]:
    """Each gripper's samples inside a complete step, with the jaws' latest state."""
    _, blobs = column(topics.GRIPPER_TRANSFORMS)
    sizes = np.array([len(b) for b in blobs], np.int64)
    frames = [topics.GRIPPER_FRAMES[g] for g in GRIPPERS]
    t, code, xyz, quat = decode.transforms(b"".join(blobs), sizes, frames)
    out, dropped = {}, 0
    for i, gripper in enumerate(GRIPPERS):
        state_times, state_blobs = column(topics.GRIPPER_STATES[gripper])
        state_sizes = np.array([len(b) for b in state_blobs], np.int64)
        closed, aperture = decode.gripper_states(b"".join(state_blobs), state_sizes)
        mine = np.flatnonzero(code == i)
        inside = _step_of(steps, t[mine]) >= 0
        dropped += int(np.sum(~inside))
        mine = mine[inside]
        at = np.searchsorted(state_times, t[mine], side="right") - 1
        known = at >= 0
        safe = np.maximum(at, 0)
        out[gripper] = GripperTrack(
            times=t[mine],
            position=xyz[mine],
            quaternion=quat[mine],
            closed=np.where(known, closed[safe] if len(closed) else False, False),
            aperture=np.where(known, aperture[safe] if len(aperture) else 0.0, 0.0),
        )
    return out, dropped
