"""An episode's messages as columns, and what the index and review both make of them:
which step a time falls in (`step_of`), and each gripper pose sample with the jaws'
state at its time (`gripper_poses`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from knotlog.schemas import decode, topics
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.mcapio.spans import Spans

GRIPPERS = tuple(topics.GRIPPER_FRAMES)  # ("left", "right"); gripper code i is GRIPPERS[i]
_FRAMES = [topics.GRIPPER_FRAMES[g] for g in GRIPPERS]


@dataclass(frozen=True)
class Column:
    """The messages of one topic: their log times and where their payloads lie in `data`
    (a file's chunks, decompressed end to end), in file order."""

    data: bytes
    spans: Spans

    @property
    def times(self) -> NDArray[np.int64]:
        return self.spans.times

    def payloads(self) -> list[bytes]:
        return self.spans.payloads(self.data)

    def views(self) -> list[memoryview]:
        view = memoryview(self.data)  # slices of a view copy nothing
        starts, ends = self.spans.starts.tolist(), self.spans.ends.tolist()
        return [view[a:b] for a, b in zip(starts, ends, strict=True)]

    def array(self) -> NDArray[np.uint8]:
        return np.frombuffer(self.data, np.uint8)

    def in_time_order(self) -> Column:
        """The same messages by log time (file order among equal times)."""
        order = np.argsort(self.spans.times, kind="stable")
        spans = self.spans
        return Column(self.data, Spans(spans.times[order], spans.starts[order], spans.ends[order]))


def step_of(results: Sequence[StepResult], times: NDArray[np.int64]) -> NDArray[np.int64]:
    """Index into `results` (in step order) of the step each time falls in ([start, end]),
    or -1."""
    starts = np.array([r.start_time_ns for r in results], np.int64)
    ends = np.array([r.end_time_ns for r in results], np.int64)
    k = np.searchsorted(starts, times, side="right") - 1
    inside = k >= 0
    inside[inside] = times[inside] <= ends[k[inside]]
    return np.where(inside, k, -1)


@dataclass(frozen=True)
class GripperPoses:
    """Every transform of some foxglove.FrameTransforms messages, in their order, with the
    state of its gripper's jaws at its time (the latest state logged at or before it)."""

    times: NDArray[np.int64]  # the transform's timestamp, ns
    codes: NDArray[np.int64]  # its child frame: index into GRIPPERS, -1 for another frame
    position: NDArray[np.float64]  # (n, 3)
    rotation: NDArray[np.float64]  # (n, 4), xyzw
    closed: NDArray[np.bool_]  # False where not known
    aperture: NDArray[np.float64]  # m; NaN where not known
    known: NDArray[np.bool_]  # False: no state of its gripper at or before it


def gripper_poses(transforms: Column, states: Mapping[str, Column]) -> GripperPoses:
    """The gripper transforms of `transforms`, each joined with the state (`states`: the
    knotlog.GripperState messages of each of GRIPPERS) of its gripper at its time."""
    times, codes, xyz, quat = decode.transforms_at(
        transforms.array(), transforms.spans.starts, transforms.spans.ends, _FRAMES
    )
    closed = np.zeros(len(times), np.bool_)
    aperture = np.full(len(times), np.nan)
    known = np.zeros(len(times), np.bool_)
    columns = [states[gripper] for gripper in GRIPPERS]
    if all(c.data is transforms.data for c in columns):  # both grippers' at once
        all_closed, all_aperture = decode.gripper_states_at(
            transforms.array(),
            np.concatenate([c.spans.starts for c in columns]),
            np.concatenate([c.spans.ends for c in columns]),
        )
    else:
        decoded = [
            decode.gripper_states_at(c.array(), c.spans.starts, c.spans.ends) for c in columns
        ]
        all_closed, all_aperture = (np.concatenate(d) for d in zip(*decoded, strict=True))
    first = 0
    for code, column in enumerate(columns):
        last = first + len(column.times)
        state_closed, state_aperture = all_closed[first:last], all_aperture[first:last]
        first = last
        order = np.argsort(column.times, kind="stable")
        state_times = column.times[order]
        mine = (codes == code).nonzero()[0]
        at = np.searchsorted(state_times, times[mine], side="right") - 1  # latest state
        ok = at >= 0
        closed[mine[ok]] = state_closed[order][at[ok]]
        aperture[mine[ok]] = state_aperture[order][at[ok]]
        known[mine[ok]] = True
    return GripperPoses(times, codes, xyz, quat, closed, aperture, known)
