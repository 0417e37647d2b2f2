"""Where the loop is, read off an ordered rope polyline and its topology."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.primitives.frames import loop_polyline, unit
from knotlog.recorder.topology import Topology


@dataclass(frozen=True)
class Loop:
    points: NDArray[np.float64]  # the loop, from the crossing round to it again
    crossing_xy: NDArray[np.float64]

    @property
    def centre_xy(self) -> NDArray[np.float64]:
        return np.asarray(self.points[:, :2].mean(axis=0), dtype=np.float64)

    def point_at(self, fraction: float) -> NDArray[np.float64]:
        i = round(fraction * (len(self.points) - 1))
        return np.asarray(self.points[i], dtype=np.float64)

    def outward(self, point: NDArray[np.float64]) -> NDArray[np.float64]:
        return unit(np.asarray(point[:2] - self.centre_xy, dtype=np.float64))

    def apex(self) -> NDArray[np.float64]:
        d = np.linalg.norm(self.points[:, :2] - self.crossing_xy, axis=1)
        return np.asarray(self.points[int(np.argmax(d))], dtype=np.float64)


def first_loop(points: NDArray[np.float64], topology: Topology) -> Loop | None:
    loop = loop_polyline(points, topology)
    if len(loop) < 4:
        return None
    return Loop(loop, np.asarray(topology.crossings[0].point_xy))
