"""One episode file read into columns for review: the rope's link centres over time, each
gripper's pose and jaws over time, each step's scene cloud and result (with, in a guarded
file, the guard's choice), and the guard the file was recorded with.

Files are read as the index reads them (`knotlog.schemas.episode_file`): a complete file
through its summary, with every CRC checked; a file cut short record by record up to its
last complete record, as `NonSeekingReader` does before it raises at the torn tail.
Only steps whose `/step/result` was written count as complete; the samples of a step in
progress when the file was cut are dropped, and `Episode.loss` says what was lost.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.index import recovery
from knotlog.schemas import topics
from knotlog.schemas.clouds import cloud_points, points
from knotlog.schemas.episode_columns import GRIPPERS, gripper_poses, step_of
from knotlog.schemas.episode_file import (
    Columns,
    EpisodeFile,
    episode_infos,
    step_results,
)
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.mcapio.damage import DamagedFileError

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
    guard: str | None = None  # the `guard` metadata (JSON) of a guarded file; None unguarded


def load(path: Path) -> Episode:
    """The complete part of an episode file; `KnotlogError` (one line) when it has none."""
    with EpisodeFile.open(path) as file:
        return _episode(path, file)


def _episode(path: Path, file: EpisodeFile) -> Episode:
    meta = file.metadata
    column = file.columns(_WANTED)
    steps = step_results(column)
    infos = episode_infos(column)
    if not steps:
        raise DamagedFileError("truncated", "no complete step to show")
    dropped = 0
    rope_column = column(topics.ROPE_LINKS).in_time_order()
    rope_times, rope_payloads = rope_column.times, rope_column.payloads()
    keep = np.flatnonzero(step_of(steps, rope_times) >= 0)
    dropped += len(rope_times) - len(keep)
    rope = np.stack([points(rope_payloads[i]) for i in keep.tolist()]) if len(keep) else None
    n_links = rope.shape[1] if rope is not None else 0
    grippers, lost = _grippers(steps, column)
    dropped += lost
    clouds: dict[int, tuple[int, NDArray[np.float32]]] = {}
    scene = column(topics.SCENE_POINTS).in_time_order()
    for k, t, payload in zip(
        step_of(steps, scene.times), scene.times, scene.payloads(), strict=True
    ):
        if k >= 0:
            clouds[steps[k].index] = (int(t), cloud_points(payload))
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
        content_hash=hashlib.sha256(file.mcap.data).hexdigest(),
        steps=steps,
        rope_times=rope_times[keep],
        rope=rope if rope is not None else np.zeros((0, n_links, 3)),
        grippers=grippers,
        clouds=clouds,
        camera=camera,
        loss=loss,
        guard=meta.get("guard") or None,
    )


def _grippers(steps: list[StepResult], column: Columns) -> tuple[dict[str, GripperTrack], int]:
    """Each gripper's samples inside a complete step, with the jaws' latest state."""
    poses = gripper_poses(
        column(topics.GRIPPER_TRANSFORMS).in_time_order(),
        {g: column(t) for g, t in topics.GRIPPER_STATES.items()},
    )
    out, dropped = {}, 0
    for i, gripper in enumerate(GRIPPERS):
        mine = np.flatnonzero(poses.codes == i)
        inside = step_of(steps, poses.times[mine]) >= 0
        dropped += int(np.sum(~inside))
        mine = mine[inside]
        out[gripper] = GripperTrack(
            times=poses.times[mine],
            position=poses.position[mine],
            quaternion=poses.rotation[mine],
            closed=poses.closed[mine],
            aperture=np.where(poses.known[mine], poses.aperture[mine], 0.0),
        )
    return out, dropped
