"""What the robot remembers from step to step: its own past commands and what it saw.

The rule: planners see the camera's cloud of this step and this `Memory`, nothing else
(never the simulator's state). The memory holds only what the robot itself did or saw:

- which end of the rope it treats as the standing end (chosen in the first picture, the
  end nearer world -x, then followed from picture to picture) and how long the rope
  looked in that first picture, when it lay untangled;
- where its gripper last laid the working end down (`EndPlacement`: the commanded tool
  point at release, the end's heading then, and which step did it).

A placement is forgotten when the step that made it failed (the label says the rope is
not where the plan meant it to be), when any later step runs (it moved the rope), and
when the next picture contradicts it (no rope in the cloud near where the end was laid).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

# The end is laid down with the tool point this close above the table: a cloud with no
# rope point this close (in the table plane) to the release point does not show it there.
PLACEMENT_SEEN_M = 0.015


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
    working_end_step: int | None = None  # the step that laid it

    def seen(self, standing_end_xy: NDArray[np.float64], rope_length_m: float) -> Memory:
        """After a picture: the standing end as now seen (the length only the first time)."""
        return replace(
            self,
            standing_end_xy=(float(standing_end_xy[0]), float(standing_end_xy[1])),
            rope_length_m=self.rope_length_m if self.rope_length_m is not None else rope_length_m,
        )

    def check_against(self, points_in_world: NDArray[np.floating]) -> Memory:
        """Forget the working end's placement if the cloud shows no rope where it was laid."""
        if self.working_end is None:
            return self
        cloud = np.asarray(points_in_world, dtype=np.float64).reshape(-1, 3)
        laid = np.asarray(self.working_end.point_in_world[:2])
        if len(cloud) and float(np.min(np.linalg.norm(cloud[:, :2] - laid, axis=1))) <= (
            PLACEMENT_SEEN_M
        ):
            return self
        return replace(self, working_end=None, working_end_step=None)

    def after_step(self, step: int, placement: EndPlacement | None, success: bool) -> Memory:
        """After a step ran and was judged: keep the end's new placement if it succeeded;
        any earlier placement is forgotten either way (the step moved the rope)."""
        keep = placement if success else None
        return replace(self, working_end=keep, working_end_step=step if keep else None)
