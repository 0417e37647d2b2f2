"""The rope as the camera sees it: an ordered skeleton estimated from the scene point cloud.

Seen from above, a crossing is an X in the rope's footprint (the over strand covers the
under strand's gap). So the ordering works in the table plane: find every X (where the
footprint is wide in every direction), cut it out, and what is left are clean strands,
each easy to order on its own. At each X the strand ends are paired up again (two
strands that cross alternate around it), and the strands are chained from a tip.
Heights come last: the raised part of an X is the over strand's top, so it lies along
the over strand; the other one's hidden heights are interpolated, not read off the top.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from knotlog.core.errors import KnotlogError

Array = NDArray[np.float64]
Index = NDArray[np.intp]
_End = tuple[int, int]  # (strand, 0 for its start / 1 for its end)
Kinds = NDArray[np.int8]  # per path point: _ON_STRAND, _ACROSS or _HIDDEN
_ON_STRAND, _ACROSS, _HIDDEN = 0, 1, 2

_STEP_M = 0.005  # spacing of the internal polylines: a crossing spans only ~3 cm
_CELL_M = 0.003  # the footprint is flattened to one point per cell this size
_LINK_M = 0.006  # footprint points this close are neighbours (4 mm voxels, any angle)
_UNPAIRED = 1.2  # radians: leaving an end unpaired beats pairing it round a sharp bend


class RopeNotFound(KnotlogError):  # noqa: N818 - the name callers catch
    """The cloud holds nothing that looks like a rope; the message says why."""


@dataclass(frozen=True, eq=False)
class RopeEstimate:
    """Ordered points along the rope (one end to the other), z on its visible top surface."""

    skeleton_in_world: Array  # (K, 3), ~1 cm apart
    length_m: float
    # Fraction of the rope's footprint within a radius (+3 mm) of the skeleton: well
    # below 1 means part of what was seen is not explained (a tangle it could not read).
    coverage: float = 1.0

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

    def fraction_of(self, point: ArrayLike) -> float:
        """Arc-length fraction of the skeleton point nearest `point` (3D, so over/under differ)."""
        p = np.asarray(point, dtype=np.float64)
        a, b = self.skeleton_in_world[:-1], self.skeleton_in_world[1:]
        ab = b - a
        t = np.clip(np.sum((p - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0, 1)
        i = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))
        return float((self._arc[i] + t[i] * (self._arc[i + 1] - self._arc[i])) / self._arc[-1])

    def reversed(self) -> RopeEstimate:
        return RopeEstimate(self.skeleton_in_world[::-1].copy(), self.length_m, self.coverage)


def estimate_rope(
    points_in_world: ArrayLike,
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
    calls on similar clouds. Raises RopeNotFound if no rope-like cluster is present; a
    low `coverage` on the result means a tangle it could only partly read.
    """
    pts = np.asarray(points_in_world, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1) & (pts[:, 2] <= max_height_m)]
    pts = pts[np.lexsort(pts.T[::-1])]  # the same cloud in any order gives the same answer
    if len(pts) >= min_points:
        pts = _largest_cluster(pts, rope_radius_m)
    extent = float(np.linalg.norm(np.ptp(pts[:, :2], axis=0))) if len(pts) else 0.0
    if len(pts) < min_points or extent < min_length_m:
        raise RopeNotFound(
            f"largest cluster below {max_height_m} m has {len(pts)} points, {extent:.3f} m"
            f" across (need {min_points} points, {min_length_m} m)"
        )
    flat = _flatten(pts, _CELL_M)
    path, kind = _order(flat, rope_radius_m)
    path, kind = _extend_ends(path, kind, flat[:, :2], rope_radius_m)
    if _arc_length(path) < min_length_m:
        raise RopeNotFound(f"traced only {_arc_length(path):.3f} m of rope")
    path = gaussian_filter1d(path, 1.0, axis=0, mode="nearest")  # slice centres wobble ~1 mm
    skeleton = _resample(np.column_stack([path, _heights(path, kind, pts)]), spacing_m)
    if tuple(skeleton[-1, :2]) < tuple(skeleton[0, :2]):
        skeleton = skeleton[::-1]
    gap, _ = cKDTree(path).query(flat[:, :2], distance_upper_bound=rope_radius_m + 0.003)
    return RopeEstimate(skeleton, _arc_length(skeleton), float(np.mean(np.isfinite(gap))))


# --- ordering ----------------------------------------------------------------------------


def _order(flat: Array, radius: float) -> tuple[Array, Kinds]:
    """Centreline in the table plane from one end to the other, ~5 mm apart, and what
    each of its points is: on a strand, across a crossing, or hidden under one."""
    xy = flat[:, :2]
    # Up to four readings of the crossings: as found, or with the flat stretches that run
    # on from a crossing split off it; each with and without tips ending in crossings.
    # The chain that explains the most of the footprint wins (by 2 %: else the first).
    best: tuple[float, Array, Kinds] | None = None
    raised = flat[:, 2] > 3 * radius
    for junction in _junction_readings(xy, radius, raised):
        for tips in (True, False):
            path, kind = _order_with(flat, junction, radius, tips=tips)
            gap, _ = cKDTree(path).query(xy, distance_upper_bound=radius + 0.003)
            explained = float(np.mean(np.isfinite(gap)))
            if best is None or explained > best[0] + 0.02:
                best = (explained, path, kind)
    assert best is not None
    return best[1], best[2]


def _through_tip(end: _End, strands: list[Array], blob: Array, radius: float) -> Array | None:
    """The far part of a tip that runs on into a crossing: the footprint straight ahead of
    the end, to where the crossing's blob stops (a short strand of two points)."""
    heading = _end_geometry(end, strands)[1]
    p = _end_point(end, strands)
    u = np.array([np.cos(heading), np.sin(heading)])
    rel = blob - p
    along, across = rel @ u, rel @ np.array([-u[1], u[0]])
    ahead = (along > 0.01) & (along < 0.04) & (np.abs(across) < radius)
    if not np.any(ahead):
        return None
    reach = float(along[ahead].max())
    return np.array([p + (reach - _STEP_M) * u, p + reach * u])


def _junction_readings(
    xy: Array, radius: float, raised: NDArray[np.bool_]
) -> list[NDArray[np.int64]]:
    """The crossings as found, and (when it differs) with flat stretches split off."""
    plain = _junctions(xy, radius)
    split = _junctions(xy, radius, raised=raised)
    return [plain] if np.array_equal(plain, split) else [plain, split]


def _order_with(
    flat: Array, junction: NDArray[np.int64], radius: float, *, tips: bool
) -> tuple[Array, Kinds]:
    """The chain for one reading of the crossings; with `tips`, a crossing with three
    ends is read as a strand running through and a tip ending in it."""
    xy = flat[:, :2]
    strands, meets = _strands(xy, junction)
    if not strands:
        raise RopeNotFound("the rope's footprint is all crossings")
    partner: dict[_End, _End] = {}
    under: set[frozenset[_End]] = set()
    for j in sorted(set(meets.values())):
        ends = [e for e, m in meets.items() if m == j]
        if len(ends) == 1:  # a dead end: a tip curled into a hook or a knot, not a crossing
            (s, side), tip = ends[0], _along_blob(xy[junction == j], _end_point(ends[0], strands))
            strands[s] = np.vstack([tip[::-1], strands[s]] if side == 0 else [strands[s], tip])
            continue
        # A strand lying on another reaches well above a single strand's top.
        inside = flat[junction == j]
        raised = bool(np.max(inside[:, 2]) > 3 * radius)
        centre = inside[:, :2].mean(axis=0) if tips else None
        pairs = _pair_at(ends, strands, raised, centre=centre)
        if tips and raised and len(ends) == 3 and len(pairs) == 2:
            # A tip ending in a crossing: carry it on through, so the crossing is seen.
            (tip_end,) = [e for e in ends if e not in pairs]
            beyond = _through_tip(tip_end, strands, inside[:, :2], radius)
            if beyond is not None:
                strands.append(beyond)
                new_end = (len(strands) - 1, 0)
                pairs = {**pairs, tip_end: new_end, new_end: tip_end}
        partner.update(pairs)
        links = {frozenset(p) for p in pairs.items()}
        if len(links) == 2 and len(ends) in (3, 4):
            lower = _under(list(links), strands, flat[(junction == j) & (flat[:, 2] > 3 * radius)])
            if lower is not None:
                under.add(lower)
    # Ends meeting no crossing are tips, or face each other across a dropout.
    loose = [(s, k) for s in range(len(strands)) for k in (0, 1) if (s, k) not in partner]
    if len(loose) > 1:
        group = components(np.array([_end_point(e, strands) for e in loose]), 0.03)
        for g in sorted(set(group.tolist())):
            members = [e for e, h in zip(loose, group, strict=True) if h == g]
            partner.update(_pair_straight(members, strands))
    return _chain(strands, partner, under)


def _junctions(
    xy: Array, radius: float, raised: NDArray[np.bool_] | None = None
) -> NDArray[np.int64]:
    """Label (>= 0) of the crossing each footprint point lies in, -1 if none.

    Within 1.2 cm a single strand is a band, narrow across; at an X the spread across
    is much larger. Cores are grown by 1.2 cm, so that the arms leaving a crossing, which
    touch near its centre, come apart. Strands lying side by side look wide too: where such
    a flat stretch runs on from a crossing (the over strand's top is `raised`), it is split
    off (see `_split_flat`), so the crossing keeps its four arms."""
    tree = cKDTree(xy)
    adj = tree.sparse_distance_matrix(tree, 0.012, output_type="coo_matrix").tocsr()
    adj.data[:] = 1.0
    adj.setdiag(1.0)
    n = np.asarray(adj.sum(axis=1)).ravel()
    mx, my = adj @ xy[:, 0] / n, adj @ xy[:, 1] / n
    sxx, syy = adj @ xy[:, 0] ** 2 / n - mx**2, adj @ xy[:, 1] ** 2 / n - my**2
    sxy = adj @ (xy[:, 0] * xy[:, 1]) / n - mx * my
    half = (sxx + syy) / 2
    minor = half - np.sqrt(np.maximum(half**2 - (sxx * syy - sxy**2), 0.0))
    wide = minor > (0.96 * radius) ** 2
    core = np.flatnonzero(wide)
    label = np.full(len(xy), -1, dtype=np.int64)
    if len(core):
        grown = np.unique(np.concatenate(tree.query_ball_point(xy[core], 0.012)).astype(np.intp))
        # Link generously: the under strand can peek out between the over strand and
        # its parallax shadow, and that still belongs to the same crossing.
        label[grown] = components(xy[grown], 0.01)
        if raised is not None:
            label = _split_flat(xy, label, wide, raised)
    return label


_CROSSING_REACH_M = 0.012  # a crossing's footprint lies this close to its raised top


def _split_flat(
    xy: Array, label: NDArray[np.int64], wide: NDArray[np.bool_], raised: NDArray[np.bool_]
) -> NDArray[np.int64]:
    """Split off the flat part of junctions that hold a crossing.

    A junction grown from a crossing and from strands lying side by side next to it (a
    tip laid along the loop, a kink) is one blob, and its ends cannot be paired as a
    crossing's. Its points farther than a crossing's reach from the raised top are cut
    out: there, only the wide points grown a little (the side-by-side stretch) stay a
    junction, each its own; the rest (the strands between) are free again."""
    out = label.copy()
    next_label = int(label.max()) + 1
    for j in np.unique(label[label >= 0]):
        member = np.flatnonzero(label == j)
        top = member[raised[member]]
        if len(top) < 3:
            continue
        d, _ = cKDTree(xy[top]).query(xy[member])
        far = member[d > _CROSSING_REACH_M]
        if len(far) == 0:
            continue
        out[far] = -1
        core = far[wide[far]]
        if len(core) == 0:
            continue
        near, _ = cKDTree(xy[core]).query(xy[far])
        keep = far[near <= 0.006]
        parts = components(xy[keep], 0.01)
        out[keep] = parts + next_label
        next_label += int(parts.max()) + 1
    # Relabel densely, in a fixed order.
    used = np.unique(out[out >= 0])
    remap = np.full(next_label, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return np.where(out >= 0, remap[np.maximum(out, 0)], -1)


def _strands(xy: Array, junction: NDArray[np.int64]) -> tuple[list[Array], dict[_End, int]]:
    """Centrelines of the strands between crossings, and the crossing each end meets."""
    free = np.flatnonzero(junction < 0)
    crossing = np.flatnonzero(junction >= 0)
    near_crossing = cKDTree(xy[crossing]) if len(crossing) else None
    strands: list[Array] = []
    label = components(xy[free], _LINK_M)
    for k in range(int(label.max()) + 1 if len(label) else 0):
        member = xy[free[label == k]]
        along = _along_band(member)
        # Centres of 5 mm slices across the band, in order along it.
        part = np.floor(along / _STEP_M).astype(np.intp)
        count = np.bincount(part)
        sums = np.column_stack([np.bincount(part, member[:, c]) for c in (0, 1)])
        line: Array = sums[count > 0] / count[count > 0, None]
        if near_crossing is None:
            strands.append(line)
            continue
        # A band that only skirts a crossing is not cut by it; cut it where it touches.
        dist, _ = near_crossing.query(line, distance_upper_bound=_LINK_M)
        touch = np.isfinite(dist)
        touch[[0, -1]] = False
        keep = np.flatnonzero(~touch)
        strands += [line[r] for r in np.split(keep, np.flatnonzero(np.diff(keep) > 1) + 1)]
    strands = [line for line in strands if _arc_length(line) >= 0.01]  # specks
    meets: dict[_End, int] = {}
    if near_crossing is not None and strands:
        # The crossing nearest an end's last slice (within ~1 cm) is the one it meets.
        ends = np.array([line[i] for line in strands for i in (0, -1)])
        dist, idx = near_crossing.query(ends, distance_upper_bound=0.015)
        for i in np.flatnonzero(np.isfinite(dist)):
            meets[(int(i) // 2, int(i) % 2)] = int(junction[crossing[idx[i]]])
    return strands, meets


def _along_blob(blob: Array, entry: Array) -> Array:
    """Centres of 5 mm slices through a blob, by distance within it from `entry`."""
    nodes = np.vstack([entry, blob])
    pairs = cKDTree(nodes).query_pairs(_LINK_M, output_type="ndarray").reshape(-1, 2)
    door = np.flatnonzero(np.linalg.norm(blob - entry, axis=1) < 0.015) + 1  # as in meets
    pairs = np.vstack([pairs, np.column_stack([np.zeros_like(door), door])])
    w = np.linalg.norm(nodes[pairs[:, 0]] - nodes[pairs[:, 1]], axis=1)
    graph = coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(len(nodes),) * 2)
    dist = dijkstra(graph, directed=False, indices=0)[1:]
    reach = np.isfinite(dist)
    part = np.floor(dist[reach] / _STEP_M).astype(np.intp)
    count = np.bincount(part)
    sums = np.column_stack([np.bincount(part, blob[reach, c]) for c in (0, 1)])
    line: Array = sums[count > 0] / count[count > 0, None]
    return line


def _along_band(member: Array) -> Array:
    """Distance along a band (one strand's footprint) from one of its tips."""
    centred = member - member.mean(axis=0)
    along = centred @ np.linalg.svd(centred, full_matrices=False)[2][0]
    if np.ptp(along) > 0.04:  # long enough to bend: measure along the band itself
        pairs = cKDTree(member).query_pairs(_LINK_M, output_type="ndarray").reshape(-1, 2)
        w = np.linalg.norm(member[pairs[:, 0]] - member[pairs[:, 1]], axis=1)
        graph = coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(len(member),) * 2)
        first = dijkstra(graph, directed=False, indices=int(np.argmin(along)))
        if np.all(np.isfinite(first)):  # double sweep: the farthest point is a tip
            along = dijkstra(graph, directed=False, indices=int(np.argmax(first)))
    # A short band (cut between crossings, often as wide as long) is straight enough.
    return np.asarray(along - along.min())


def _end_point(end: _End, strands: list[Array]) -> Array:
    point: Array = strands[end[0]][-1 if end[1] else 0]
    return point


def _end_geometry(end: _End, strands: list[Array]) -> tuple[Array, float, float]:
    """A strand end: position, outward heading (rad) and curvature going outwards (1/m).

    A crossing cuts ~3 cm out of each strand; where a strand bends through it, the
    curvature says where it comes out. The last two slices are skipped: the cut is
    oblique to the band, so their centres sit off to one side."""
    line = strands[end[0]] if end[1] else strands[end[0]][::-1]
    line = line[:-2] if len(line) >= 8 else line
    n = len(line)

    def heading(a: int, b: int) -> float:
        d = line[b] - line[a]
        return float(np.arctan2(d[1], d[0]))

    if n < 9:  # too short to tell a bend
        return line[-1], heading(max(n - 5, 0), n - 1) if n > 1 else 0.0, 0.0
    outer, inner = heading(n - 5, n - 1), heading(n - 9, n - 5)
    return line[-1], outer, _wrap(outer - inner) / (4 * _STEP_M)


def _pair_at(
    ends: list[_End], strands: list[Array], raised: bool, centre: Array | None = None
) -> dict[_End, _End]:
    """Pair the strand ends around one junction.

    Two strands that cross alternate around the crossing (A, B, A, B), so a raised
    junction with four ends pairs opposite ends, however the strands bend inside it.
    Two ends only are a bend too tight to pass for a band, three on a flat junction a
    hooked tip. Anything else (strands touching side by side, crossings run together)
    pairs for the least bend."""
    if len(ends) == 2 and ends[0][0] != ends[1][0]:
        return {ends[0]: ends[1], ends[1]: ends[0]}
    if len(ends) == 3 and not raised and len({e[0] for e in ends}) == 2:
        # A tip hooked round onto itself: the rope comes in, bends round, and the short
        # piece beyond the bend ends here too. Join the rope to that piece's nearer end.
        (one,) = [e for e in ends if sum(f[0] == e[0] for f in ends) == 1]
        near = min(
            (e for e in ends if e != one),
            key=lambda e: float(np.linalg.norm(_end_point(e, strands) - _end_point(one, strands))),
        )
        return {one: near, near: one}
    if len(ends) == 3 and raised and centre is not None:
        # A crossing one of whose strands ends in it (a tip just tucked under or laid
        # over): the strand that runs through leaves on the far side from where it came
        # in; the third end is a tip.
        angle = [np.arctan2(*(_end_point(e, strands) - centre)[::-1]) for e in ends]
        sep, a, b = max(
            (abs(_wrap(float(angle[i] - angle[k]))), i, k)
            for i in range(3)
            for k in range(i + 1, 3)
            if ends[i][0] != ends[k][0]
        )
        if sep > np.radians(135.0):
            return {ends[a]: ends[b], ends[b]: ends[a]}
    if len(ends) == 4 and raised:
        rel = np.array([_end_point(e, strands) for e in ends])
        rel -= rel.mean(axis=0)
        a, b, c, d = (ends[i] for i in np.argsort(np.arctan2(rel[:, 1], rel[:, 0])))
        if a[0] != c[0] and b[0] != d[0]:
            return {a: c, c: a, b: d, d: b}
    return _pair_straight(ends, strands)


def _pair_straight(ends: list[_End], strands: list[Array]) -> dict[_End, _End]:
    """Pair ends for the least total bend (exhaustive search: groups are small)."""
    geo = [_end_geometry(e, strands) for e in ends]
    cost: dict[tuple[int, int], float] = {}
    for a in range(len(ends)):
        for b in range(a + 1, len(ends)):
            if ends[a][0] == ends[b][0]:
                continue  # both ends of one strand: that would close a loop
            (pa, ha, ka), (pb, hb, kb) = geo[a], geo[b]
            gap = pb - pa
            span = float(np.linalg.norm(gap))
            # Out of a and into b: the turn made, less what the ends' curvatures explain
            # (b's counts reversed: it was measured going out of b) ...
            turn = _wrap(hb + np.pi - ha)
            bend = abs(turn - span * (ka - kb) / 2)
            if span > 0.005:  # ... and the gap must lie along that arc: at half the turn
                bend += abs(_wrap(float(np.arctan2(gap[1], gap[0])) - ha - turn / 2))
            if bend < 2 * _UNPAIRED:
                cost[(a, b)] = bend
    best: tuple[float, list[tuple[int, int]]] = (np.inf, [])

    def search(left: list[int], total: float, chosen: list[tuple[int, int]]) -> None:
        nonlocal best
        if total >= best[0]:
            return
        if not left:
            best = (total, chosen)
            return
        a, rest = left[0], left[1:]
        search(rest, total + _UNPAIRED, chosen)
        for b in rest:
            if (a, b) in cost:
                search([r for r in rest if r != b], total + cost[(a, b)], [*chosen, (a, b)])

    search(list(range(min(len(ends), 10))), 0.0, [])
    return {ends[i]: ends[j] for a, b in best[1] for i, j in ((a, b), (b, a))}


def _under(
    links: list[frozenset[_End]], strands: list[Array], raised: Array
) -> frozenset[_End] | None:
    """Which of two crossing pairs runs underneath: the raised part of a crossing is the
    over strand's top, so it lies along the over strand's line and across the other's."""
    if len(raised) < 5:
        return None
    xy = raised[:, :2] - raised[:, :2].mean(axis=0)
    axis = np.linalg.svd(xy, full_matrices=False)[2][0]
    along = []
    for link in links:
        a, b = (_end_point(e, strands) for e in link)
        along.append(abs(float((b - a) @ axis)) / max(float(np.linalg.norm(b - a)), 1e-9))
    if abs(along[0] - along[1]) < 0.2:
        return None  # no clear call: leave both as seen
    return links[int(np.argmin(along))]


def _bridge(a: _End, b: _End, strands: list[Array]) -> Array:
    """Points across a junction from end `a` to end `b` (both exclusive), on the cubic
    that leaves `a` and enters `b` along their headings: strands bend through crossings."""
    ha, hb = _end_geometry(a, strands)[1], _end_geometry(b, strands)[1]
    pa, pb = _end_point(a, strands), _end_point(b, strands)
    span = float(np.linalg.norm(pb - pa))
    n = max(int(span / _STEP_M), 1)
    t = np.linspace(0.0, 1.0, n + 1)[1:-1, None]
    ta, tb = span * np.array([np.cos(ha), np.sin(ha)]), -span * np.array([np.cos(hb), np.sin(hb)])
    h00, h10, h01, h11 = (
        2 * t**3 - 3 * t**2 + 1,
        t**3 - 2 * t**2 + t,
        3 * t**2 - 2 * t**3,
        t**3 - t**2,
    )
    return np.asarray(h00 * pa + h10 * ta + h01 * pb + h11 * tb)


def _chain(
    strands: list[Array], partner: dict[_End, _End], under: set[frozenset[_End]]
) -> tuple[Array, Kinds]:
    """The longest chain of strands from an unpaired end through the pairings, and the
    kind of each of its points."""
    starts = [(s, k) for s in range(len(strands)) for k in (0, 1) if (s, k) not in partner]
    best: tuple[float, Array, Kinds] = (-1.0, np.zeros((0, 2)), np.zeros(0, np.int8))
    for start in starts or [(0, 0)]:
        parts: list[Array] = []
        flags: list[Kinds] = []
        seen: set[int] = set()
        end: _End | None = start
        while end is not None and end[0] not in seen:
            s, side = end
            seen.add(s)
            parts.append(strands[s] if side == 0 else strands[s][::-1])
            flags.append(np.full(len(parts[-1]), _ON_STRAND, dtype=np.int8))
            end = partner.get((s, 1 - side))
            if end is not None and end[0] not in seen:
                parts.append(_bridge((s, 1 - side), end, strands))
                hidden = frozenset({(s, 1 - side), end}) in under
                flags.append(np.full(len(parts[-1]), _HIDDEN if hidden else _ACROSS, np.int8))
        path = np.vstack(parts)
        if _arc_length(path) > best[0] + 1e-9:
            best = (_arc_length(path), path, np.concatenate(flags))
    return best[1], best[2]


# --- geometry ----------------------------------------------------------------------------


def _largest_cluster(pts: Array, radius: float) -> Array:
    """The biggest cluster (linked within 3 cm in xy), after dropping lone specks."""
    tree = cKDTree(pts[:, :2])
    pts = pts[tree.query_ball_point(pts[:, :2], 2 * radius, return_length=True) >= 4]
    if len(pts) == 0:
        return pts
    # Link coarse cells rather than points: far fewer pairs to look at.
    cells, member = np.unique(np.floor(pts[:, :2] / 0.01), axis=0, return_inverse=True)
    label = components(cells * 0.01, 0.031)[member.ravel()]
    biggest: Array = pts[label == np.argmax(np.bincount(label))]
    return biggest


def components(xy: Array, link: float) -> NDArray[np.int64]:
    """Label of each point's connected group, points linked when at most `link` apart;
    labels count up in the order of each group's first point."""
    pairs = cKDTree(xy).query_pairs(link, output_type="ndarray").reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(xy),) * 2)
    return np.asarray(connected_components(graph, directed=False)[1], dtype=np.int64)


def _flatten(pts: Array, cell: float) -> Array:
    """One point per occupied `cell` of the table plane: (x, y) centroid and top height.

    Seen from above, a tube's sides stack several voxels along its edges; even density
    keeps slice centres and spreads honest."""
    key = np.floor(pts[:, :2] / cell).astype(np.int64)
    _, inverse, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    sums = np.zeros((len(count), 2))
    np.add.at(sums, inverse, pts[:, :2])
    top = np.full(len(count), -np.inf)
    np.maximum.at(top, inverse, pts[:, 2])
    return np.column_stack([sums / count[:, None], top])


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def _arc_length(path: Array) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _resample(path: Array, spacing: float) -> Array:
    """Evenly spaced points along a polyline, keeping both of its ends."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    t = np.linspace(0.0, s[-1], max(2, round(s[-1] / spacing) + 1))
    return np.column_stack([np.interp(t, s, path[:, k]) for k in range(path.shape[1])])


def _extend_ends(path: Array, kind: Kinds, xy: Array, radius: float) -> tuple[Array, Kinds]:
    """Redo the last centimetre at each end along the rope's heading, out to the tip:
    the end slices of a band are short of it and lean with the end cap."""
    if len(path) > 12:
        path, kind = path[2:-2], kind[2:-2]
    out, flags = [path], [kind]
    for end in (0, 1):
        p = path[-1] if end else path[0]
        u = p - (path[max(len(path) - 7, 0)] if end else path[min(6, len(path) - 1)])
        if np.linalg.norm(u) < 1e-9:
            continue
        u /= np.linalg.norm(u)
        rel = xy - p
        along = rel @ u
        mask = (along > 0) & (along < 0.03) & (np.abs(rel @ np.array([-u[1], u[0]])) < radius)
        if np.any(mask):
            out.insert(2 * end, (p + float(along[mask].max()) * u)[None])
            flags.insert(2 * end, np.zeros(1, dtype=np.int8))
    return np.vstack(out), np.concatenate(flags)


def _heights(path: Array, kind: Kinds, pts: Array) -> Array:
    """Visible top height along the path; where it runs underneath, interpolated.

    The 80th percentile of the points nearby is the top without a stray voxel; across a
    crossing the search is wider, since the path there is drawn, not measured."""
    tree = cKDTree(pts[:, :2])
    z = np.full(len(path), np.nan)
    for i, (p, k) in enumerate(zip(path, kind, strict=True)):
        near = tree.query_ball_point(p, 0.004 if k == _ON_STRAND else 0.006)
        if near and k != _HIDDEN:
            top = np.sort(pts[near, 2])
            z[i] = float(top[int((0.8 if k == _ON_STRAND else 0.9) * (len(top) - 1))])
    ok = np.flatnonzero(np.isfinite(z))
    if len(ok) == 0:
        return np.zeros(len(path))
    return np.asarray(np.interp(np.arange(len(z)), ok, z[ok]), dtype=np.float64)
