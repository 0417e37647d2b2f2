"""Geometry the planners and post-conditions share: the rope's own frame and its loop."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.topology import Topology


def unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0])


def rope_axes(
    standing_end: NDArray[np.float64], working_end: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """u along the rope from the standing end, v to its left, both in the table plane."""
    u = unit(np.asarray(working_end[:2] - standing_end[:2], dtype=np.float64))
    return u, np.array([-u[1], u[0]])


def xyz(xy: NDArray[np.float64], z: float) -> NDArray[np.float64]:
    return np.array([float(xy[0]), float(xy[1]), z])


def loop_polyline(points: NDArray[np.float64], topology: Topology) -> NDArray[np.float64]:
    """Points of the first loop: from its crossing's first visit to its second."""
    if not topology.crossings:
        return np.zeros((0, 3))
    c = topology.crossings[0]
    return np.asarray(points[c.segment_a + 1 : c.segment_b + 1], dtype=np.float64)


def polygon_area(xy: NDArray[np.float64]) -> float:
    if len(xy) < 3:
        return 0.0
    x, y = xy[:, 0], xy[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


def end_to_end_m(points: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(points[-1, :2] - points[0, :2]))
