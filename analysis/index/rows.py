"""The step, trajectory and cloud rows of one episode, as Arrow tables, from its decoded
messages. Columns are built with numpy and Arrow compute, never row by row."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from analysis.index import decode, tables
from recorder.log import topics
from schemas.generated.knotlog.step_result_pb2 import StepResult

GRIPPERS = tuple(topics.GRIPPER_FRAMES)  # ("left", "right")
_FRAMES = list(topics.GRIPPER_FRAMES.values())  # frame i: GRIPPERS[i]


@dataclass(frozen=True)
class Column:
    """The messages of one topic: log times, and the payloads one by one (small topics)
    or end to end (`McapFile.Spans.joined`, large ones) with their `sizes`."""

    times: NDArray[np.int64]
    payloads: list[bytes]
    joined: bytes = b""
    sizes: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))  # joined's


def from_tuples(table: tables.Table, rows: Sequence[tuple[object, ...]]) -> pa.Table:
    columns: list[Sequence[object]] = (
        list(zip(*rows, strict=True)) if rows else [[] for _ in table.schema]
    )
    return pa.Table.from_arrays(
        [pa.array(c, type=f.type) for c, f in zip(columns, table.schema, strict=True)],
        schema=table.schema,
    )


def _step_of(results: Sequence[StepResult], times: NDArray[np.int64]) -> NDArray[np.int64]:
    """Index into `results` of the step each time falls in ([start, end]), or -1."""
    starts = np.array([r.start_time_ns for r in results], np.int64)
    ends = np.array([r.end_time_ns for r in results], np.int64)
    k = np.searchsorted(starts, times, side="right") - 1
    inside = k >= 0
    inside[inside] = times[inside] <= ends[k[inside]]
    return np.where(inside, k, -1)


def steps(
    results: Sequence[StepResult],
    episode_id: int,
    scene_times: NDArray[np.int64],
    scene_sizes: Sequence[int],
) -> pa.Table:
    points: list[int | None] = [None] * len(results)
    for k, size in zip(_step_of(results, scene_times).tolist(), scene_sizes, strict=True):
        if k >= 0:
            points[k] = size
    return from_tuples(
        tables.STEPS,
        [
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
            )
            for r, n in zip(results, points, strict=True)
        ],
    )


def clouds(results: Sequence[StepResult], episode_id: int, scene: Column) -> pa.Table:
    """The scene cloud of each step, its points as FLOAT[3][]."""
    which = _step_of(results, scene.times)
    keep = [i for i, k in enumerate(which.tolist()) if k >= 0]
    arrays = [decode.cloud_points(scene.payloads[i]) for i in keep]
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
    episode_id: int,
    transforms: Column,
    states: Mapping[str, Column],
) -> pa.Table:
    """One row per gripper pose sample inside a step, with the jaws' state at that time."""
    times, codes, xyz, quat = decode.transforms(transforms.joined, transforms.sizes, _FRAMES)
    closed = np.zeros(len(times), np.bool_)
    aperture = np.full(len(times), np.nan)
    known = np.zeros(len(times), np.bool_)
    for code, gripper in enumerate(GRIPPERS):
        column = states[gripper]
        state_closed, state_aperture = decode.gripper_states(column.joined, column.sizes)
        order = np.argsort(column.times, kind="stable")
        state_times = column.times[order]
        mine = np.flatnonzero(codes == code)
        at = np.searchsorted(state_times, times[mine], side="right") - 1  # latest state
        ok = at >= 0
        closed[mine[ok]] = state_closed[order][at[ok]]
        aperture[mine[ok]] = state_aperture[order][at[ok]]
        known[mine[ok]] = True
    which = _step_of(results, times) if results else np.full(len(times), -1)
    keep = np.flatnonzero((which >= 0) & (codes >= 0))
    keep = keep[np.lexsort((codes[keep], times[keep]))]
    step_numbers = np.array([r.index for r in results], np.int32)
    names = pc.take(pa.array(GRIPPERS), pa.array(codes[keep]))
    columns = [
        pa.array(np.full(len(keep), episode_id, np.int64)),
        pa.array(step_numbers[which[keep]] if len(keep) else np.zeros(0, np.int32)),
        names,
        pa.array(times[keep]),
        *(pa.array(xyz[keep, i]) for i in range(3)),
        *(pa.array(quat[keep, i]) for i in range(4)),
        pa.array(closed[keep], mask=~known[keep]),
        pa.array(aperture[keep], mask=~known[keep]),
    ]
    return pa.Table.from_arrays(columns, schema=tables.TRAJECTORIES.schema)
