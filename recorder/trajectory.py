"""Planned gripper motions: timed waypoints with the jaw state to reach at each."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from knotlog.recorder.geometry import Pose


@dataclass(frozen=True)
class Waypoint:
    time_s: float
    pose: Pose
    closed: bool
    # Jaw opening to hold while open (from this waypoint on); None: the gripper's widest.
    opening_m: float | None = None


@dataclass(frozen=True)
class GripperTrajectory:
    """Waypoints of one gripper, in time order. Between waypoints the motion is a smooth
    (cubic ease) interpolation; the jaws switch when a waypoint is reached."""

    gripper: str
    waypoints: tuple[Waypoint, ...]

    @property
    def duration_s(self) -> float:
        return self.waypoints[-1].time_s

    def sample(
        self, times_s: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Positions (T, 3), xyzw quaternions (T, 4) and jaw states (T,) at these times,
        all at once: the executor samples a whole step before running it."""
        wps = self.waypoints
        knots, t, reached = self._reached(times_s)
        seg = np.clip(reached, 0, len(wps) - 2)
        span = np.maximum(knots[seg + 1] - knots[seg], 1e-9)
        u = np.clip((t - knots[seg]) / span, 0.0, 1.0)
        u = u * u * (3.0 - 2.0 * u)  # ease in and out of every waypoint
        pos = np.array([w.pose.position for w in wps])
        positions = (1.0 - u)[:, None] * pos[seg] + u[:, None] * pos[seg + 1]
        # Slerp over the eased parameter: knot k of the spline sits at "time" k.
        rotations = Rotation.from_quat([w.pose.orientation for w in wps])
        quats = Slerp(np.arange(len(wps), dtype=np.float64), rotations)(seg + u).as_quat()
        closed_at_knot = np.array([w.closed for w in wps])
        closed = closed_at_knot[reached]
        return positions, np.asarray(quats, dtype=np.float64), closed

    def openings(self, times_s: NDArray[np.float64]) -> list[float | None]:
        """The open-jaw width asked for at these times (None: the gripper's widest)."""
        _, _, reached = self._reached(times_s)
        return [self.waypoints[i].opening_m for i in reached]

    def _reached(
        self, times_s: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
        """Waypoint times, these times clipped to the trajectory, and per time the index
        of the last waypoint reached (whose jaw settings hold until the next)."""
        knots = np.array([w.time_s for w in self.waypoints])
        t = np.clip(np.asarray(times_s, dtype=np.float64), knots[0], knots[-1])
        return knots, t, np.searchsorted(knots, t, side="right") - 1


@dataclass(frozen=True)
class StepPlan:
    """What one step asks of both grippers; a gripper not in `trajectories` stays home."""

    primitive: str
    trajectories: tuple[GripperTrajectory, ...]

    @property
    def duration_s(self) -> float:
        return max(t.duration_s for t in self.trajectories)
