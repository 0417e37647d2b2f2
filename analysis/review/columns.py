"""Rows sent in columns: every temporal row of a review recording goes through
`send_columns` on the two timelines, `sim_time` (a duration: the log's simulation time in
nanoseconds, shifted when steps are replayed one after another) and `step` (a sequence);
and which samples belong to which step."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from knotlog.analysis.review.episode import Episode
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult


class Sender:
    """`send(path, times, which, columns)`: rows at log times `times` (ns), of the steps
    `which` (indices into the steps being logged), on both timelines."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        steps: Sequence[StepResult],
        *,
        shift_ns: int = 0,
        sequence: int | None = None,
    ) -> None:
        self.rec, self.shift_ns, self.sequence = rec, shift_ns, sequence
        self.numbers = np.array([s.index for s in steps], np.int64)

    def __call__(
        self, path: str, times: NDArray[np.int64], which: NDArray[np.int64], columns: object
    ) -> None:
        if not len(times):
            return
        if self.sequence is None:
            sequence = self.numbers[which]  # the step's index in its episode
        else:
            sequence = np.full(len(times), self.sequence)
        indexes = [
            rr.TimeColumn("sim_time", duration=(times + self.shift_ns).astype("timedelta64[ns]")),
            rr.TimeColumn("step", sequence=sequence),
        ]
        self.rec.send_columns(path, indexes=indexes, columns=columns)  # type: ignore[arg-type]


def within(
    episode: Episode, steps: Sequence[StepResult], times: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Index into `steps` of the step each time falls in, or -1: [start, end), or [start,
    end] when no step of the episode starts at that end (a time on the boundary of two
    steps belongs to the later one, as in the index)."""
    starts = {s.start_time_ns for s in episode.steps}
    out = np.full(len(times), -1, np.int64)
    for k, s in enumerate(steps):
        before_end = times < s.end_time_ns
        if s.end_time_ns not in starts:
            before_end |= times == s.end_time_ns
        out[(times >= s.start_time_ns) & before_end] = k
    return out
