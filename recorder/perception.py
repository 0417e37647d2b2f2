"""The rope as seen by the camera: an ordered skeleton estimated from the scene point cloud.

Tracing works in the table plane (x, y). Seen from above the rope's footprint is
continuous even where it passes under itself (the over strand covers the gap), so a
tracer with momentum goes straight through a crossing as a "+" and never has to decide
which strand is which. Points near the traced path are consumed; a strand reaching a
region that an earlier pass consumed coasts straight across it. Heights are filled in
afterwards, and at each crossing the strand whose flanks sit lower is the under strand:
its hidden heights are interpolated instead of read off the over strand's top.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from recorder.exceptions import KnotlogError

Array = NDArray[np.float64]


class RopeNotFound(KnotlogError):
    """The cloud holds nothing that looks like a rope; the message says why."""


@dataclass(frozen=True, eq=False)
class RopeEstimate:
    """Ordered points along the rope (one end to the other), z on its visible top surface."""

    skeleton_in_world: Array  # (K, 3)
    length_m: float

    def __post_init__(self) -> None:
        pts = np.array(self.skeleton_in_world, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ValueError(f"skeleton must be (K>=2, 3), got {pts.shape}")
        pts.setflags(write=False)
        object.__setattr__(self, "skeleton_in_world", pts)

    @functools.cached_property
    def _arc(self) -> Array:
        seg = np.linalg.norm(np.diff(self.skeleton_in_world, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def ends_in_world(self) -> Array:
        return self.skeleton_in_world[[0, -1]].copy()

    def point_at(self, fraction: float) -> Array:
        s = float(np.clip(fraction, 0.0, 1.0)) * self._arc[-1]
        return np.array([np.interp(s, self._arc, c) for c in self.skeleton_in_world.T])

    def tangent_at(self, fraction: float) -> Array:
        """Unit direction of travel (towards fraction 1) in the table plane."""
        k = len(self._arc) - 1
        s = float(np.clip(fraction, 0.0, 1.0)) * self._arc[-1]
        i = int(np.clip(np.searchsorted(self._arc, s, side="right") - 1, 0, k - 1))
        # One segment either side, so a single noisy skeleton point does not swing it.
        d = self.skeleton_in_world[min(i + 2, k)] - self.skeleton_in_world[max(i - 1, 0)]
        d[2] = 0.0
        n = float(np.linalg.norm(d))
        return d / n if n > 0 else np.array([1.0, 0.0, 0.0])

    def fraction_of(self, point: NDArray[np.floating]) -> float:
        """Arc-length fraction of the skeleton point nearest `point` (3D, so over/under differ)."""
        a, b = self.skeleton_in_world[:-1], self.skeleton_in_world[1:]
        ab = b - a
        t = np.clip(np.sum((np.asarray(point) - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0, 1)
        dist = np.linalg.norm(a + t[:, None] * ab - point, axis=1)
        i = int(np.argmin(dist))
        total = self._arc[-1]
        return float((self._arc[i] + t[i] * (self._arc[i + 1] - self._arc[i])) / total)

    def reversed(self) -> RopeEstimate:
        return RopeEstimate(self.skeleton_in_world[::-1].copy(), self.length_m)


_TURNS = np.radians(np.arange(-45.0, 45.1, 5.0))  # candidate headings per step
_REACH = np.arange(1, 6) * 0.004  # sample points along a candidate ray


def _unit(angle: float) -> Array:
    return np.array([np.cos(angle), np.sin(angle)])


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True)
class _Tracer:
    """Walks the footprint in the table plane; see the module docstring.

    Each step picks the heading whose 2 cm ray stays longest on the rope, preferring
    points not yet consumed and, on a tie, going straight. Through a crossing the
    straight ray and the ray along the other strand are both fully on the rope, so the
    tie-break keeps the trace on its own strand.
    """

    tree: cKDTree  # over xy
    xy: Array
    step: float
    radius: float
    max_gap: float
    hit: float = 0.0035  # a ray sample is on the rope if a point is this close
    used_weight: float = 0.4

    @property
    def consume(self) -> float:
        return self.radius + 0.003

    def walk(self, start: Array, heading: Array, used: NDArray[np.bool_]) -> list[Array]:
        """Centres from `start` (exclusive) to where our strand ends."""
        p = start
        angle = float(np.arctan2(heading[1], heading[0]))
        turn_rate = 0.0  # radians per step, so the prediction follows a bend
        path: list[Array] = []
        retrace = 0
        for _ in range(10_000):
            predicted = angle + turn_rate
            found = self._ray_step(p, predicted, used)
            if found is None:
                found = self._jump(p, predicted, used), True
                if found[0] is None:
                    break
            q, fresh = found
            assert q is not None
            # Only consumed rope ahead for a while: we are retracing an earlier pass.
            retrace = 0 if fresh else retrace + 1
            if retrace * self.step > 0.04:
                break
            move = q - p
            new_angle = float(np.arctan2(move[1], move[0]))
            turn = _wrap(new_angle - angle) * self.step / max(float(np.hypot(*move)), self.step)
            turn_rate = float(np.clip(0.5 * turn_rate + 0.5 * turn, -0.4, 0.4))
            angle = new_angle
            self._consume(p, q, used)
            path.append(q)
            p = q
        return path[: len(path) - retrace]

    def _ray_step(
        self, p: Array, predicted: float, used: NDArray[np.bool_]
    ) -> tuple[Array, bool] | None:
        near = np.asarray(self.tree.query_ball_point(p, _REACH[-1] + self.hit), dtype=np.intp)
        if len(near) == 0:
            return None
        rel = self.xy[near] - p
        weight = np.where(used[near], self.used_weight, 1.0)
        angles = predicted + _TURNS
        dirs = np.column_stack([np.cos(angles), np.sin(angles)])
        samples = _REACH[None, :, None] * dirs[:, None, :]  # (turns, reach, 2)
        d2 = np.sum((samples[:, :, None, :] - rel[None, None]) ** 2, axis=-1)
        on = np.max(np.where(d2 < self.hit**2, weight, 0.0), axis=-1)  # (turns, reach)
        on *= np.cumprod(on > 0, axis=1)  # a ray counts only until it first leaves the rope
        score = on.sum(axis=1) - 0.1 * np.abs(_TURNS) / np.radians(10.0)
        best = int(np.argmax(score))
        if on[best, 1] == 0:
            return None  # no rope a step ahead in any direction
        heading = angles[best]
        q = p + self.step * _unit(heading)
        return self._recentre(q, heading, used), bool(np.any(on[best] == 1.0))

    def _recentre(self, q: Array, heading: float, used: NDArray[np.bool_]) -> Array:
        """Nudge the step onto the middle of the free footprint (at most 2 mm)."""
        near = np.asarray(self.tree.query_ball_point(q, self.radius + 0.001), dtype=np.intp)
        near = near[~used[near]]
        if len(near) < 3:
            return q
        normal = _unit(heading + np.pi / 2)
        shift = float(np.median((self.xy[near] - q) @ normal))
        return q + normal * float(np.clip(shift, -0.002, 0.002))

    def _jump(self, p: Array, predicted: float, used: NDArray[np.bool_]) -> Array | None:
        """A gap (dropout or occlusion) ends the footprint: look further straight ahead."""
        for turn in np.radians([0.0, 10.0, -10.0]):
            for dist in np.arange(1.5 * self.step, self.max_gap + 1e-9, self.step / 2):
                c = p + dist * _unit(predicted + turn)
                near = np.asarray(self.tree.query_ball_point(c, self.radius), dtype=np.intp)
                free = near[~used[near]]
                if len(free) >= 3:
                    return np.asarray(self.xy[free].mean(axis=0))
        return None

    def _consume(self, a: Array, b: Array, used: NDArray[np.bool_]) -> None:
        mid, half = (a + b) / 2, float(np.linalg.norm(b - a)) / 2
        near = np.asarray(self.tree.query_ball_point(mid, self.consume + half), dtype=np.intp)
        if len(near) == 0:
            return
        ab = b - a
        t = np.clip((self.xy[near] - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        dist = np.linalg.norm(self.xy[near] - (a + t[:, None] * ab), axis=1)
        used[near[dist <= self.consume]] = True


def estimate_rope(
    points_in_world: NDArray[np.floating],
    *,
    rope_radius_m: float = 0.005,
    max_height_m: float = 0.06,
    spacing_m: float = 0.01,
    min_points: int = 20,
    min_length_m: float = 0.05,
) -> RopeEstimate:
    """Ordered skeleton of the rope in a scene cloud (table already removed).

    Points above `max_height_m` (grippers lifted away) are ignored. The first skeleton
    point is the end with the smaller x (then y), so the order does not flip between
    calls on similar clouds. Raises RopeNotFound if no rope-like cluster is present.
    """
    pts = np.asarray(points_in_world, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1) & (pts[:, 2] <= max_height_m)]
    if len(pts) < min_points:
        raise RopeNotFound(f"only {len(pts)} points below {max_height_m} m (need {min_points})")
    pts = _largest_cluster(pts, link_m=0.03)
    xy = pts[:, :2]
    extent = float(np.linalg.norm(np.ptp(xy, axis=0)))
    if len(pts) < min_points or extent < min_length_m:
        raise RopeNotFound(f"largest cluster is {len(pts)} points, {extent:.3f} m across")

    tree = cKDTree(xy)
    tracer = _Tracer(tree=tree, xy=xy, step=0.008, radius=rope_radius_m, max_gap=0.03)
    best: Array | None = None
    best_cover = -1.0
    start = xy[np.argmax(np.linalg.norm(xy - xy.mean(axis=0), axis=1))]
    for _ in range(3):  # a rope start from an extreme point is nearly always an end
        path = _trace_both_ways(tracer, start)
        cover = _coverage(path, xy, tracer.consume)
        if cover > best_cover:
            best, best_cover = path, cover
        if cover > 0.97:
            break
        start = xy[np.argmax(np.linalg.norm(xy - start, axis=1))]
    assert best is not None
    path = _extend_ends(gaussian_filter1d(best, 1.0, axis=0, mode="nearest"), xy, rope_radius_m)
    if _arc_length(path) < min_length_m:
        raise RopeNotFound(f"traced only {_arc_length(path):.3f} m of rope")
    # Refine on a fine resampling (crossing zones are only ~2 cm long), then thin out.
    fine = _unbounce(_resample(path, 0.005), rope_radius_m + 0.004)
    zone = _zone_runs(fine, rope_radius_m + 0.004)
    fine = _recentre(fine, xy, tree, rope_radius_m, zone)
    skeleton = _resample(np.column_stack([fine, _heights(fine, pts, tree, zone)]), spacing_m)
    if tuple(skeleton[-1, :2]) < tuple(skeleton[0, :2]):
        skeleton = skeleton[::-1]
    return RopeEstimate(skeleton, _arc_length(skeleton))


def _largest_cluster(pts: Array, link_m: float) -> Array:
    """Drop specks: keep the cluster (points linked within `link_m` in xy) with most points."""
    pairs = cKDTree(pts[:, :2]).sparse_distance_matrix(
        cKDTree(pts[:, :2]), link_m, output_type="coo_matrix"
    )
    _, label = connected_components(pairs, directed=False)
    return pts[label == np.argmax(np.bincount(label))]


def _trace_both_ways(tracer: _Tracer, start: Array) -> Array:
    """Trace from a point both ways; the (x, y) path from one end to the other."""
    xy = tracer.xy
    centre = xy[tracer.tree.query_ball_point(start, 1.5 * tracer.radius)].mean(axis=0)
    # Heading: principal direction of the footprint over a few rope widths.
    local = xy[tracer.tree.query_ball_point(centre, 0.03)]
    _, _, vt = np.linalg.svd(local - local.mean(axis=0), full_matrices=False)
    used = np.zeros(len(xy), dtype=bool)
    ahead = tracer.walk(centre, vt[0], used)
    behind = tracer.walk(centre, -vt[0], used)
    return np.array([*behind[::-1], centre, *ahead])


def _coverage(path: Array, xy: Array, radius: float) -> float:
    """Fraction of the points within `radius` of the path."""
    dist, _ = cKDTree(_resample(path, radius / 2)).query(xy, distance_upper_bound=radius)
    return float(np.mean(np.isfinite(dist)))


def _arc_length(path: Array) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _resample(path: Array, spacing: float) -> Array:
    """Evenly spaced points along a polyline, keeping both of its ends."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], max(2, round(s[-1] / spacing) + 1))
    return np.column_stack([np.interp(t, s, path[:, k]) for k in range(path.shape[1])])


def _extend_ends(path: Array, xy: Array, radius: float) -> Array:
    """The tracer stops a little short of each tip; reach out to the last points."""
    out = [path]
    for end in (0, 1):
        p = path[-1] if end else path[0]
        q = path[max(len(path) - 3, 0)] if end else path[min(2, len(path) - 1)]
        u = p - q
        if np.linalg.norm(u) < 1e-9:
            continue
        u = u / np.linalg.norm(u)
        rel = xy - p
        along = rel @ u
        beside = np.abs(rel @ np.array([-u[1], u[0]]))
        mask = (along > 0) & (along < 0.02) & (beside < radius)
        if np.any(mask):
            tip = p + float(along[mask].max()) * u
            out.insert(2 * end, tip[None])
    return np.vstack(out)


Runs = list[tuple[NDArray[np.intp], NDArray[np.intp]]]


def _zone_runs(fine: Array, near_m: float) -> Runs:
    """Crossing zones: stretches within `near_m` (xy) of a part of the rope >= 4 cm away
    along it, each paired with the indices of the stretch it overlaps."""
    a, ab = fine[:-1], np.diff(fine, axis=0)
    rel = fine[:, None, :] - a[None]
    t = np.clip(np.sum(rel * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0, 1)
    dist = np.linalg.norm(rel - t[..., None] * ab, axis=2)
    spacing = _arc_length(fine) / (len(fine) - 1)
    gap = np.abs(np.arange(len(fine))[:, None] - (np.arange(len(ab)) + 0.5)[None]) * spacing
    dist[gap < 0.04] = np.inf
    nearest = np.argmin(dist, axis=1)
    inside = np.flatnonzero(dist[np.arange(len(fine)), nearest] < near_m)
    if len(inside) == 0:
        return []
    runs = np.split(inside, np.flatnonzero(np.diff(inside) > 1) + 1)
    return [(run, np.unique(np.concatenate([nearest[run], nearest[run] + 1]))) for run in runs]


def _unbounce(fine: Array, near_m: float) -> Array:
    """Undo a trace that bounced off a crossing instead of going through it.

    If the trace turned onto the other strand at a crossing, it comes back along the
    loop the wrong way round and bounces again at the same crossing. Reversing the part
    between the two visits (a 2-opt move) turns both bounces into straight passes; do so
    when it straightens the path there by a clear margin.
    """
    arm = 4  # samples (2 cm) of approach either side of a zone
    for _ in range(8):
        runs = _zone_runs(fine, near_m)
        for run, partner in runs:
            later = [r for r, _ in runs if r.min() > run.max() and np.isin(r, partner).any()]
            if not later:
                continue
            lo1, hi1, lo2, hi2 = (
                int(run.min()),
                int(run.max()),
                int(later[0].min()),
                int(later[0].max()),
            )
            if lo1 - arm < 0 or hi2 + arm >= len(fine):
                continue
            into1, out1 = fine[lo1] - fine[lo1 - arm], fine[hi1 + arm] - fine[hi1]
            into2, out2 = fine[lo2] - fine[lo2 - arm], fine[hi2 + arm] - fine[hi2]
            bent = _angle(into1, out1) + _angle(into2, out2)
            straightened = _angle(into1, -into2) + _angle(-out1, out2)
            if straightened < bent - np.radians(40):
                m1, m2 = (lo1 + hi1 + 1) // 2, (lo2 + hi2 + 1) // 2
                fine = _resample(np.vstack([fine[:m1], fine[m1:m2][::-1], fine[m2:]]), 0.005)
                break
        else:
            return fine
    return fine


def _angle(u: Array, v: Array) -> float:
    cos = float(u @ v) / max(float(np.linalg.norm(u) * np.linalg.norm(v)), 1e-12)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _recentre(fine: Array, xy: Array, tree: cKDTree, radius: float, zone: Runs) -> Array:
    """Pull the trace onto the middle of the footprint; across a crossing, where the other
    strand's points would pull it sideways, draw it straight between the two sides."""
    out = fine.copy()
    tangent = np.gradient(fine, axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    for _ in range(2):
        for i, near in enumerate(tree.query_ball_point(out, radius + 0.001)):
            if near:
                out[i] += normal[i] * float(np.mean((xy[near] - out[i]) @ normal[i]))
    idx = np.arange(len(fine))
    for run, _ in zone:
        lo, hi = int(run.min()) - 1, int(run.max()) + 1
        if lo < 0 or hi >= len(fine) or (hi - lo) * 0.005 > 0.04:
            continue  # at a rope end, or too long to be straight: keep the trace
        for k in range(2):
            out[lo:hi, k] = np.interp(idx[lo:hi], [lo, hi], out[[lo, hi], k])
    return out


def _heights(fine: Array, pts: Array, tree: cKDTree, zone: Runs) -> Array:
    """Visible top height along the skeleton; hidden under-strand stretches interpolated."""
    z = np.full(len(fine), np.nan)
    for i, near in enumerate(tree.query_ball_point(fine, 0.004)):
        if near:
            z[i] = float(np.percentile(pts[near, 2], 80))
    # At a crossing both strands see the over strand's top. The over strand's flanks
    # are still raised (it drapes over the other); the under strand's are not.
    hidden = [run for run, partner in zone if _flank(z, run) + 0.002 < _flank(z, partner)]
    for run in hidden:
        z[run] = np.nan
    ok = np.isfinite(z)
    if not np.any(ok):
        return np.zeros(len(fine))
    idx = np.arange(len(z))
    return np.interp(idx, idx[ok], z[ok])


def _flank(z: Array, run: NDArray[np.intp]) -> float:
    """Mean height 1-2 cm either side of a stretch (5 mm samples)."""
    lo, hi = int(run.min()), int(run.max())
    idx = [i for i in (lo - 4, lo - 3, lo - 2, hi + 2, hi + 3, hi + 4) if 0 <= i < len(z)]
    vals = z[idx][np.isfinite(z[idx])]
    return float(vals.mean()) if len(vals) else float("nan")
