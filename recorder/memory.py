"""What the robot remembers from step to step: its own past commands and what it saw.

The rule: planners see the camera's cloud of this step and this `Memory`, nothing else
(never the simulator's state). The memory holds only what the robot itself did or saw:

- which end of the rope it treats as the standing end (chosen in the first picture, the
  end nearer world -x, then followed from picture to picture) and how long the rope
  looked in that first picture, when it lay untangled;
- where its gripper last laid the working end down (`EndPlacement`: the commanded tool
  point at release, the end's heading then, and which step did it);
- the loop's far side as it saw it when it planned that step (the far side is the part of
  the loop the step did not touch, and the next picture, of a tucked rope, often misreads
  which part of the footprint is the loop).

What a step left behind is forgotten when the step failed (the label says the rope is not
where the plan meant it to be), when any later step runs (it moved the rope), and when the
next picture contradicts it (no rope in the cloud near where the end was laid, or along
most of the remembered far side).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

# The end is laid down with the tool point this close above the table: a cloud with no
# rope point this close (in the table plane) to the release point does not show it there.
PLACEMENT_SEEN_M = 0.015
FAR_SIDE_SEEN_M = 0.015  # half the remembered far side must have rope this close


@dataclass(frozen=True)
class EndPlacement:
    """Where a plan lays the working end down: the tool point when the jaws open, and the
    direction (in the table plane) from the held point towards the end's tip."""

    gripper: str
    point_in_world: tuple[float, float, float]
    heading_xy: tuple[float, float]
    tip_ahead_m: float  # how far the tip lies ahead of the held point, along the rope

    @classmethod
    def laid(
        cls,
        gripper: str,
        point: NDArray[np.float64],
        heading: NDArray[np.float64],
        tip_ahead_m: float,
    ) -> EndPlacement:
        """From a plan's arrays: the tool point and a heading (normalised here)."""
        h = np.asarray(heading[:2], dtype=np.float64)
        h = h / max(float(np.linalg.norm(h)), 1e-12)
        x, y, z = (float(c) for c in point[:3])
        return cls(gripper, (x, y, z), (float(h[0]), float(h[1])), tip_ahead_m)

    @property
    def tip_xy(self) -> NDArray[np.float64]:
        p, h = np.asarray(self.point_in_world[:2]), np.asarray(self.heading_xy)
        return np.asarray(p + self.tip_ahead_m * h, dtype=np.float64)


@dataclass(frozen=True)
class Memory:
    """The robot's memory between steps (see the module's rule)."""

    standing_end_xy: tuple[float, float] | None = None
    rope_length_m: float | None = None  # as first seen
    working_end: EndPlacement | None = None
    far_side_xy: tuple[tuple[float, float], ...] | None = None  # polyline, world x, y
    left_by_step: int | None = None  # the step that laid the end or saw the far side

    def seen(self, standing_end_xy: NDArray[np.float64], rope_length_m: float) -> Memory:
        """After a picture: the standing end as now seen (the length only the first time)."""
        return replace(
            self,
            standing_end_xy=(float(standing_end_xy[0]), float(standing_end_xy[1])),
            rope_length_m=self.rope_length_m if self.rope_length_m is not None else rope_length_m,
        )

    def check_against(self, points_in_world: NDArray[np.floating]) -> Memory:
        """Forget what the picture contradicts: the end's placement when the cloud shows no
        rope where it was laid, the far side when it shows none along most of it."""
        cloud = np.asarray(points_in_world, dtype=np.float64).reshape(-1, 3)[:, :2]
        end, far = self.working_end, self.far_side_xy
        if end is not None and _distances(cloud, np.asarray([end.point_in_world[:2]]))[0] > (
            PLACEMENT_SEEN_M
        ):
            end = None
        if far is not None and float(np.median(_distances(cloud, np.asarray(far)))) > (
            FAR_SIDE_SEEN_M
        ):
            far = None
        if end is self.working_end and far is self.far_side_xy:
            return self
        left = self.left_by_step if end is not None or far is not None else None
        return replace(self, working_end=end, far_side_xy=far, left_by_step=left)

    def after_step(
        self,
        step: int,
        success: bool,
        *,
        working_end: EndPlacement | None = None,
        far_side_xy: NDArray[np.float64] | None = None,
    ) -> Memory:
        """After a step ran and was judged: keep what it left behind (where it laid the
        end, the far side it saw) if it succeeded; what earlier steps left is forgotten
        either way (this step moved the rope)."""
        if not success or (working_end is None and far_side_xy is None):
            return replace(self, working_end=None, far_side_xy=None, left_by_step=None)
        far = None
        if far_side_xy is not None:
            far = tuple((float(x), float(y)) for x, y in np.asarray(far_side_xy)[:, :2])
        return replace(self, working_end=working_end, far_side_xy=far, left_by_step=step)


def _distances(cloud: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per point, the distance to the nearest cloud point in the table plane (inf: none)."""
    if len(cloud) == 0:
        return np.full(len(points), np.inf)
    return np.asarray(
        np.min(np.linalg.norm(cloud[None, :, :] - points[:, None, :2], axis=2), axis=1)
    )
