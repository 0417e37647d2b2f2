"""Each gripper in review: its tool frame over time (Transform3D), a sketch of its palm
and fingers under it (Boxes3D: green open, red closed; the fingers apart by the logged
aperture), and each step's path (LineStrips3D, thick where the jaws were closed)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from knotlog.analysis.review.columns import Sender, within
from knotlog.analysis.review.episode import Episode
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

OPEN_COLOUR, CLOSED_COLOUR = (60, 190, 90), (215, 50, 50)
PATH_COLOURS = {"left": (70, 130, 230), "right": (240, 120, 40)}
# The gripper's boxes in its tool frame, as recorder/gripper.py builds them (a test checks):
# the palm, then the two fingers, whose centres move apart with the aperture.
FINGER_HALF, FINGER_CENTRE_Z = (0.008, 0.004, 0.02), -0.016
PALM_HALF, PALM_CENTRE_Z = (0.012, 0.035, 0.008), -0.044


def log_static(rec: rr.RecordingStream, path: str) -> None:
    """The boxes' sizes, once, static."""
    rec.log(
        f"{path}/jaws",
        rr.Boxes3D.from_fields(half_sizes=[PALM_HALF, FINGER_HALF, FINGER_HALF], fill_mode="solid"),
        static=True,
    )


def log_gripper(
    episode: Episode,
    steps: Sequence[StepResult],
    *,
    gripper: str,
    path: str,
    trajectory_path: str,
    send: Sender,
) -> None:
    track = episode.grippers[gripper]
    which = within(episode, steps, track.times)
    keep = np.flatnonzero(which >= 0)
    if not len(keep):
        return
    times, which = track.times[keep], which[keep]
    send(
        path,
        times,
        which,
        rr.Transform3D.columns(translation=track.position[keep], quaternion=track.quaternion[keep]),
    )
    n = len(keep)
    centres = np.zeros((n, 3, 3))
    centres[:, 0, 2] = PALM_CENTRE_Z
    offset = track.aperture[keep] / 2 + FINGER_HALF[1]
    centres[:, 1, 1], centres[:, 2, 1] = offset, -offset
    centres[:, 1:, 2] = FINGER_CENTRE_Z
    closed = track.closed[keep]
    colours = np.where(closed[:, None], CLOSED_COLOUR, OPEN_COLOUR).astype(np.uint8)
    jaws = rr.Boxes3D.columns(centers=centres.reshape(-1, 3), colors=np.repeat(colours, 3, axis=0))
    send(f"{path}/jaws", times, which, jaws.partition([3] * n))
    # The step's whole path, shown from its start: one strip per run of open or closed jaws.
    strips, colours_out, radii, lengths = [], [], [], []
    for k in range(len(steps)):
        mine = np.flatnonzero(which == k)
        runs = _runs(closed[mine])
        for a, b in runs:
            stop = min(b + 1, len(mine))  # overlap one sample, so the strips join
            strips.append(track.position[keep][mine[a:stop]])
            colours_out.append(PATH_COLOURS[gripper])
            radii.append(0.003 if closed[mine[a]] else 0.0012)
        lengths.append(len(runs))
    rows = np.flatnonzero(np.array(lengths) > 0)
    if not len(rows):
        return
    starts = np.array([steps[k].start_time_ns for k in rows.tolist()], np.int64)
    column = rr.LineStrips3D.columns(strips=strips, colors=colours_out, radii=radii)
    send(
        trajectory_path, starts, rows.astype(np.int64), column.partition([lengths[k] for k in rows])
    )


def _runs(flags: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, end) of each run of equal values."""
    if not len(flags):
        return []
    cuts = np.flatnonzero(flags[1:] != flags[:-1]) + 1
    edges = [0, *cuts.tolist(), len(flags)]
    return list(itertools.pairwise(edges))
