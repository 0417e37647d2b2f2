"""Planned gripper motions: timed waypoints with the jaw state to reach at each."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from recorder.geometry import Pose


@dataclass(frozen=True)
class Waypoint:
    time_s: float
    pose: Pose
    closed: bool


@dataclass(frozen=True)
class GripperTrajectory:
    """Waypoints of one gripper, in time order. Between waypoints the motion is a smooth
    (cubic ease) interpolation; the jaws switch when a waypoint is reached."""

    gripper: str
    waypoints: tuple[Waypoint, ...]

    @property
    def duration_s(self) -> float:
        return self.waypoints[-1].time_s

    def pose_at(self, time_s: float) -> Pose:
        wps = self.waypoints
        if time_s <= wps[0].time_s:
            return wps[0].pose
        for a, b in zip(wps, wps[1:], strict=False):
            if time_s <= b.time_s:
                span = max(b.time_s - a.time_s, 1e-9)
                u = (time_s - a.time_s) / span
                u = u * u * (3.0 - 2.0 * u)
                pa, pb_ = np.asarray(a.pose.position), np.asarray(b.pose.position)
                slerp = Slerp([0.0, 1.0], Rotation.from_quat([a.pose.orientation, b.pose.orientation]))
                q = slerp([u]).as_quat()[0]
                p = (1.0 - u) * pa + u * pb_
                return Pose((float(p[0]), float(p[1]), float(p[2])), (float(q[0]), float(q[1]), float(q[2]), float(q[3])))
        return wps[-1].pose

    def closed_at(self, time_s: float) -> bool:
        closed = self.waypoints[0].closed
        for wp in self.waypoints:
            if wp.time_s <= time_s:
                closed = wp.closed
        return closed


@dataclass(frozen=True)
class StepPlan:
    """What one step asks of both grippers; a gripper not in `trajectories` stays home."""

    primitive: str
    trajectories: tuple[GripperTrajectory, ...]

    @property
    def duration_s(self) -> float:
        return max(t.duration_s for t in self.trajectories)
