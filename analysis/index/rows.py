"""The rows of episodes, from their decoded messages: each file's as `EpisodeParts` (plain
tuples for its few episode, step and channel rows; numpy columns for its many trajectory
samples), and the Arrow tables of many files' parts at once (`tables_of`), so that a
batch of files costs one Arrow conversion per column rather than one per file."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from knotlog.analysis.index import tables
from knotlog.schemas import clouds as point_clouds
from knotlog.schemas.episode_columns import GRIPPERS, Column, gripper_poses, step_of
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult


@dataclass(frozen=True)
class Trajectory:
    """One episode's gripper pose samples, as numpy columns (rows in table order)."""

    step: NDArray[np.int32]
    gripper: NDArray[np.int8]  # index into GRIPPERS
    time_ns: NDArray[np.int64]
    pose: NDArray[np.float64]  # (7, n): x, y, z, qx, qy, qz, qw
    closed: NDArray[np.bool_]
    aperture_m: NDArray[np.float64]
    known: NDArray[np.bool_]  # False: no gripper state before the sample (closed, aperture null)


@dataclass(frozen=True)
class EpisodeParts:
    """One episode file's rows, not yet Arrow."""

    status: str  # "ok" or "recovered"
    episode_id: int
    episode: dict[str, object]  # the episodes row
    steps: Sequence[tuple[object, ...]]
    trajectory: Trajectory
    channels: Sequence[tuple[object, ...]]
    clouds: pa.Table | None  # with --clouds
    recorded_steps: int | None = None  # the episode info's step count; None without one

    @property
    def n_rows(self) -> int:
        clouds = self.clouds.num_rows if self.clouds is not None else 0
        return 1 + len(self.steps) + len(self.trajectory.time_ns) + len(self.channels) + clouds


def tables_of(parts: Sequence[EpisodeParts]) -> dict[str, pa.Table]:
    """The Arrow tables of these files' rows, one chunk per column."""
    clouds = [p.clouds for p in parts if p.clouds is not None and p.clouds.num_rows]
    return {
        tables.EPISODES.name: pa.Table.from_pylist(
            [p.episode for p in parts], schema=tables.EPISODES.schema
        ),
        tables.STEPS.name: from_tuples(tables.STEPS, [r for p in parts for r in p.steps]),
        tables.TRAJECTORIES.name: _trajectory_table(parts),
        tables.CHANNELS.name: from_tuples(tables.CHANNELS, [r for p in parts for r in p.channels]),
        tables.CLOUDS.name: (
            pa.concat_tables(clouds).combine_chunks() if clouds else tables.CLOUDS.empty()
        ),
    }


def _trajectory_table(parts: Sequence[EpisodeParts]) -> pa.Table:
    def column(name: str, dtype: type[np.generic]) -> NDArray[Any]:
        arrays = [getattr(p.trajectory, name) for p in parts]
        return np.concatenate(arrays).astype(dtype, copy=False) if arrays else np.zeros(0, dtype)

    lengths = [len(p.trajectory.time_ns) for p in parts]
    pose = np.concatenate([p.trajectory.pose for p in parts], axis=1) if parts else np.zeros((7, 0))
    unknown = ~column("known", np.bool_)
    columns = [
        pa.array(np.repeat(np.array([p.episode_id for p in parts], np.int64), lengths)),
        pa.array(column("step", np.int32)),
        pc.take(pa.array(GRIPPERS), pa.array(column("gripper", np.int8))),
        pa.array(column("time_ns", np.int64)),
        *(pa.array(row) for row in pose),  # rows of a C-ordered (7, n): no copy
        pa.array(column("closed", np.bool_), mask=unknown),
        pa.array(column("aperture_m", np.float64), mask=unknown),
    ]
    return pa.Table.from_arrays(columns, schema=tables.TRAJECTORIES.schema)


def from_tuples(table: tables.Table, rows: Sequence[tuple[object, ...]]) -> pa.Table:
    columns: list[Sequence[object]] = (
        list(zip(*rows, strict=True)) if rows else [[] for _ in table.schema]
    )
    return pa.Table.from_arrays(
        [pa.array(c, type=f.type) for c, f in zip(columns, table.schema, strict=True)],
        schema=table.schema,
    )


def steps(
    results: Sequence[StepResult],
    episode_id: int,
    scene_times: NDArray[np.int64],
    scene_sizes: Sequence[int],
) -> list[tuple[object, ...]]:
    points: list[int | None] = [None] * len(results)
    for k, size in zip(step_of(results, scene_times).tolist(), scene_sizes, strict=True):
        if k >= 0:
            points[k] = size
    return [
        (
            episode_id,
            r.index,
            r.attempted,
            r.label,
            r.reason,
            r.crossings_before,
            r.crossings_after,
            r.overhand,
            r.start_time_ns,
            r.end_time_ns,
            n,
            *_guard(r),
        )
        for r, n in zip(results, points, strict=True)
    ]


_UNGUARDED = (None,) * 5


def _guard(result: StepResult) -> tuple[object, ...]:
    """The step's guard columns: the candidate that ran, the model's label and probability
    for it, the number of candidates and their probabilities (NaN: one not planned)."""
    if not result.HasField("guard"):
        return _UNGUARDED
    g = result.guard
    candidates = list(g.candidate_probabilities)
    return (g.chosen, g.predicted, g.probability, len(candidates), candidates)


def clouds(results: Sequence[StepResult], episode_id: int, scene: Column) -> pa.Table:
    """The scene cloud of each step, its points as FLOAT[3][]."""
    which = step_of(results, scene.times)
    keep = [i for i, k in enumerate(which.tolist()) if k >= 0]
    payloads = scene.payloads()
    arrays = [point_clouds.cloud_points(payloads[i]) for i in keep]
    sizes = np.array([len(a) for a in arrays], np.int32)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int32)
    flat = np.concatenate(arrays).ravel() if arrays else np.zeros(0, np.float32)
    points = pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float32()), 3)
    columns = [
        pa.array(np.full(len(keep), episode_id, np.int64)),
        pa.array(np.array([results[which[i]].index for i in keep], np.int32)),
        pa.array(scene.times[keep]),
        pa.array(sizes),
        pa.ListArray.from_arrays(pa.array(offsets), points, type=tables.CLOUDS.schema[4].type),
    ]
    return pa.Table.from_arrays(columns, schema=tables.CLOUDS.schema)


def trajectories(
    results: Sequence[StepResult],
    transforms: Column,
    states: Mapping[str, Column],
) -> Trajectory:
    """One row per gripper pose sample inside a step, with the jaws' state at that time."""
    poses = gripper_poses(transforms, states)
    times, codes = poses.times, poses.codes
    which = step_of(results, times)
    keep = ((which >= 0) & (codes >= 0)).nonzero()[0]
    keep = keep[np.lexsort((codes[keep], times[keep]))]
    step_numbers = np.array([r.index for r in results], np.int32)
    return Trajectory(
        step_numbers[which[keep]] if len(keep) else np.zeros(0, np.int32),
        codes[keep].astype(np.int8),
        times[keep],
        np.concatenate([poses.position[keep].T, poses.rotation[keep].T]),
        poses.closed[keep],
        poses.aperture[keep],
        poses.known[keep],
    )
