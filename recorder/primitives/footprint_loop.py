"""The loop read off the cloud's footprint, for when the skeleton misses it: after
`tuck_under` the skeleton often traces only part of the rope and finds no crossing, yet
the footprint shows the loop plainly, as a hole the rope encloses."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from knotlog.recorder.primitives.loop_geometry import Loop

CELL_M = 0.004  # the footprint's raster
TABLE_BAND_M = 0.06  # cloud points lower than this are rope lying on the table
MIN_HOLE_M2 = 4e-4  # a smaller hole is a gap between strands, not a loop
ROPE_RADIUS_M = 0.005  # the loop's strands run this far outside the hole's edge
MARGIN_CELLS = 3


def footprint_loop(points: NDArray[np.float32], standing: NDArray[np.float64]) -> Loop | None:
    """The largest hole the rope's footprint encloses, as a loop along the rope around it,
    starting (and ending) at its point nearest the standing end; None if there is none."""
    cloud = np.asarray(points, dtype=np.float64)
    cloud = cloud[cloud[:, 2] < TABLE_BAND_M]
    if len(cloud) < 10:
        return None
    lo = cloud[:, :2].min(axis=0) - MARGIN_CELLS * CELL_M
    cells = np.floor((cloud[:, :2] - lo) / CELL_M).astype(np.int64)
    occupied = np.zeros(tuple(cells.max(axis=0) + MARGIN_CELLS + 1), dtype=bool)
    occupied[cells[:, 0], cells[:, 1]] = True
    occupied = ndimage.binary_closing(occupied, structure=np.ones((3, 3)))
    holes, n = ndimage.label(ndimage.binary_fill_holes(occupied) & ~occupied)
    if n == 0:
        return None
    areas = np.bincount(holes.ravel())[1:] * CELL_M**2
    if float(areas.max()) < MIN_HOLE_M2:
        return None
    hole = holes == int(np.argmax(areas)) + 1
    # Out to the strands' centre line; anything lying inside the loop (the tucked end) too.
    # (A cell and a hole cell's centre lie half a cell inside their edges.)
    region = ndimage.distance_transform_edt(~hole) * CELL_M <= ROPE_RADIUS_M + CELL_M
    region = ndimage.binary_fill_holes(region)
    edge = np.argwhere(region & ~ndimage.binary_erosion(region))
    xy = lo + (edge + 0.5) * CELL_M
    start = int(np.argmin(np.linalg.norm(xy - standing[:2], axis=1)))
    xy = _walk(xy, start)
    xy = np.vstack([xy, xy[:1]])
    z = np.full((len(xy), 1), float(np.median(cloud[:, 2])))
    return Loop(np.hstack([xy, z]), xy[0].copy())


def _walk(xy: NDArray[np.float64], start: int) -> NDArray[np.float64]:
    """The edge cells in order round the edge: from `start`, always on to the nearest
    cell not yet visited (two cells away at most)."""
    order = [start]
    seen = np.zeros(len(xy), dtype=bool)
    seen[start] = True
    while True:
        d = np.linalg.norm(xy - xy[order[-1]], axis=1)
        d[seen] = np.inf
        i = int(np.argmin(d))
        if d[i] > 2.5 * CELL_M:
            break
        order.append(i)
        seen[i] = True
    return xy[order]
