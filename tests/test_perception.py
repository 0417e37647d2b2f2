"""Tests for recorder.perception on synthetic rope clouds with known centrelines.

Each cloud is what an overhead camera would see: the top half of a 5 mm tube around the
centreline, with under-strand points hidden beneath over strands removed, voxelised at 4 mm.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from recorder.perception import RopeEstimate, RopeNotFound, estimate_rope

Points = NDArray[np.float64]
RADIUS = 0.005
LENGTH = 0.9


def _resample(xy: Points, spacing: float) -> tuple[Points, Points]:
    """Points every `spacing` metres along a polyline, and their arc lengths."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], int(math.ceil(s[-1] / spacing)) + 1)
    return np.column_stack([np.interp(t, s, xy[:, k]) for k in range(xy.shape[1])]), t


def _crossings(xy: Points, s: Points, min_arc: float = 0.03) -> list[tuple[float, float]]:
    """Arc lengths (s_first, s_second) of each self-crossing of a densely sampled curve."""
    close = cKDTree(xy).query_pairs(0.0015, output_type="ndarray")
    close = close[np.abs(s[close[:, 0]] - s[close[:, 1]]) > min_arc]
    found: list[tuple[float, float]] = []
    for i, j in sorted(close.tolist(), key=lambda ij: np.sum((xy[ij[0]] - xy[ij[1]]) ** 2)):
        a, b = sorted((s[i], s[j]))
        if all(abs(a - fa) > min_arc or abs(b - fb) > min_arc for fa, fb in found):
            found.append((a, b))
    return sorted(found)


def make_centreline(xy: Points, over_first: tuple[bool, ...] = ()) -> Points:
    """Scale a planar curve to the rope length and lift over-strands by one diameter.

    `over_first[k]` says whether, at the k-th crossing (by arc length of its first pass),
    the first pass is the one on top. The lift has a 1 cm plateau and 2 cm cosine ramps.
    """
    xy = xy - xy.mean(axis=0)
    xy *= LENGTH / np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))
    xy, s = _resample(xy, 0.001)
    z = np.full(len(xy), RADIUS)
    found = _crossings(xy, s)
    assert len(found) == len(over_first), f"curve has {len(found)} crossings"
    for (a, b), first_on_top in zip(found, over_first, strict=True):
        d = np.abs(s - (a if first_on_top else b))
        ramp = np.clip((0.03 - d) / 0.02, 0.0, 1.0)
        z = np.maximum(z, RADIUS + 2 * RADIUS * 0.5 * (1 - np.cos(np.pi * ramp)))
    return np.column_stack([xy, z])


def visible_cloud(centre: Points, rng: np.random.Generator | None = None) -> Points:
    """The 4 mm voxel cloud an overhead camera would see of a tube around `centre`."""
    centre, s = _resample(centre, 0.001)
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    side = np.column_stack([-tangent[:, 1], tangent[:, 0], np.zeros(len(centre))])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    up = np.cross(tangent, side)
    angle = np.linspace(0.0, np.pi, 25)
    ring = np.cos(angle)[None, :, None] * side[:, None] + np.sin(angle)[None, :, None] * up[:, None]
    surface = (centre[:, None] + RADIUS * ring).reshape(-1, 3)
    owner = np.repeat(s, len(angle))
    # Hidden: inside another part of the tube's footprint and below that part's top surface.
    tree = cKDTree(centre[:, :2])
    hidden = np.zeros(len(surface), dtype=bool)
    for k, near in enumerate(tree.query_ball_point(surface[:, :2], RADIUS)):
        other = [j for j in near if abs(s[j] - owner[k]) > 3 * RADIUS]
        if other:
            rho2 = np.sum((centre[other, :2] - surface[k, :2]) ** 2, axis=1)
            top = centre[other, 2] + np.sqrt(np.maximum(RADIUS**2 - rho2, 0.0))
            hidden[k] = bool(np.any(top > surface[k, 2] + 1e-4))
    points = surface[~hidden]
    if rng is not None:
        points = points + rng.normal(0.0, 0.001, points.shape)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(cloud.voxel_down_sample(0.004).points)


def trochoid(loops: int) -> Points:
    """Curve with `loops` curls in a row, each closing with one crossing."""
    t = np.linspace(-0.75 * np.pi, (2 * loops - 2 + 0.75) * np.pi, 2000)
    return np.column_stack([0.6 * t - np.sin(t), -np.cos(t)])


def _hermite(p0: Points, t0: Points, p1: Points, t1: Points, n: int = 200) -> Points:
    h = np.linspace(0.0, 1.0, n)[:, None]
    return (
        (2 * h**3 - 3 * h**2 + 1) * p0
        + (h**3 - 2 * h**2 + h) * t0
        + (-2 * h**3 + 3 * h**2) * p1
        + (h**3 - h**2) * t1
    )


def open_trefoil() -> Points:
    """Overhand-knot shadow: a trefoil cut open at one lobe, its tails led outwards."""
    t = np.linspace(np.pi / 3 + 0.5, np.pi / 3 + 2 * np.pi - 0.5, 2000)
    xy = np.column_stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t)])
    tails = []
    for end, inner in ((xy[0], xy[1]), (xy[-1], xy[-2])):
        heading = (end - inner) / np.linalg.norm(end - inner)
        out = end / np.linalg.norm(end)
        far = end + 2.5 * (out + 0.6 * heading)
        tails.append(_hermite(end, 3.0 * heading, far, 2.0 * out)[1:])
    return np.vstack([tails[0][::-1], xy, tails[1]])


def u_shape() -> Points:
    a = np.linspace(0.0, np.pi, 300)
    bend = np.column_stack([0.1 * np.cos(a), 0.1 * np.sin(a)])
    leg = np.linspace(-0.3, 0.0, 300)[:-1]
    right = np.column_stack([np.full_like(leg, 0.1), leg])
    left = np.column_stack([np.full_like(leg, -0.1), leg[::-1]])
    return np.vstack([right, bend[1:], left])


SHAPES: dict[str, tuple[Points, tuple[bool, ...]]] = {
    "straight": (np.column_stack([np.linspace(-1, 1, 100), np.zeros(100)]), ()),
    "u": (u_shape(), ()),
    "loop": (trochoid(1), (True,)),
    "loop_under": (trochoid(1), (False,)),
    "two_crossings": (trochoid(2), (True, False)),
    "overhand": (open_trefoil(), (True, False, True)),
}
