"""Rope topology from an ordered polyline: self-crossings seen from above and their o/u string.

After Berkeley lfd's ``knot_classifier.py``: project on the table plane (x, y), find where
non-adjacent segments cross, and walk the rope writing ``o`` (over) or ``u`` (under) at each hit.
As there, the o/u string alone is not enough to call an overhand: the walk must also meet the
crossings in the trefoil's Gauss-code order (see ``is_trefoil_walk``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import groupby

import numpy as np
from numpy.typing import NDArray

_OVERHAND = "uououo"
_FLIP = str.maketrans("ou", "uo")
# Faithful to the rule we were given: the simplified string must equal the pattern exactly.
_OVERHAND_FORMS = frozenset({_OVERHAND, _OVERHAND[::-1], _OVERHAND.translate(_FLIP)})


@dataclass(frozen=True)
class Crossing:
    """One self-crossing of the projected rope; strand ``a`` is the one met first from points[0]."""

    segment_a: int  # index of the earlier segment along the rope
    segment_b: int  # later segment, always >= segment_a + 2
    t_a: float  # position along each segment, in [0, 1)
    t_b: float
    s_a: float  # arc length from the first point to the crossing on each strand, metres (3D)
    s_b: float
    point_xy: tuple[float, float]
    a_is_over: bool  # equal heights count as b over
    height_gap_m: float  # |z_a - z_b| at the crossing; small values mean an unsure o/u call


@dataclass(frozen=True)
class Topology:
    """Crossings (ordered by ``s_a``) and the o/u string walked from the first point.

    ``walk[k]`` is the index into ``crossings`` of the k-th hit, whose letter is ``sequence[k]``;
    every crossing appears twice in it.
    """

    crossings: tuple[Crossing, ...]
    sequence: str
    walk: tuple[int, ...]

    @property
    def n_crossings(self) -> int:
        return len(self.crossings)

    @property
    def overhand(self) -> bool:
        return is_trefoil_walk(self.walk, self.sequence)


def _as_points(points: NDArray[np.float64]) -> NDArray[np.float64]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array of x, y, z; got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("points must be finite (found NaN or inf)")
    return p


def _cross2(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def crossings(points: NDArray[np.float64]) -> tuple[Crossing, ...]:
    """All self-crossings of the polyline's (x, y) projection, ordered by ``s_a``.

    Segments meet only if they properly intersect with parameters in [0, 1) on both, so a
    crossing through a shared vertex counts once; parallel and collinear overlaps never count.
    """
    p = _as_points(points)
    n_seg = len(p) - 1
    if n_seg < 3:  # a crossing needs segments i and i + 2
        return ()
    start, delta = p[:-1], np.diff(p, axis=0)
    lo = np.minimum(p[:-1, :2], p[1:, :2])
    hi = np.maximum(p[:-1, :2], p[1:, :2])

    # Bounding-box prefilter over all non-adjacent pairs keeps the exact test to a few candidates.
    near = np.ones((n_seg, n_seg), dtype=bool)
    for ax in range(2):  # per axis on 2-D arrays: much faster than a 3-D compare and .all()
        near &= (lo[:, None, ax] <= hi[None, :, ax]) & (lo[None, :, ax] <= hi[:, None, ax])
    i, j = np.nonzero(np.triu(near, k=2))

    da, db = delta[i, :2], delta[j, :2]
    r = start[j, :2] - start[i, :2]
    denom = _cross2(da, db)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = _cross2(r, db) / denom
        u = _cross2(r, da) / denom
    hit = (denom != 0.0) & (t >= 0.0) & (t < 1.0) & (u >= 0.0) & (u < 1.0)
    i, j, t, u = i[hit], j[hit], t[hit], u[hit]

    # The segment parameter is the same in 3D as in projection, so it interpolates z and length.
    z_a = start[i, 2] + t * delta[i, 2]
    z_b = start[j, 2] + u * delta[j, 2]
    seg_len = np.linalg.norm(delta, axis=1)
    arc = np.concatenate(([0.0], np.cumsum(seg_len)))
    s_a = arc[i] + t * seg_len[i]
    s_b = arc[j] + u * seg_len[j]
    xy = start[i, :2] + t[:, None] * delta[i, :2]

    order = np.lexsort((t, i))
    return tuple(
        Crossing(
            segment_a=int(i[k]),
            segment_b=int(j[k]),
            t_a=float(t[k]),
            t_b=float(u[k]),
            s_a=float(s_a[k]),
            s_b=float(s_b[k]),
            point_xy=(float(xy[k, 0]), float(xy[k, 1])),
            a_is_over=bool(z_a[k] > z_b[k]),
            height_gap_m=float(abs(z_a[k] - z_b[k])),
        )
        for k in order
    )


def _walk(found: tuple[Crossing, ...]) -> tuple[str, tuple[int, ...]]:
    # Each crossing is met twice; sort the hits by (segment, t), i.e. by position along the rope.
    hits = [(c.segment_a, c.t_a, c.a_is_over, k) for k, c in enumerate(found)]
    hits += [(c.segment_b, c.t_b, not c.a_is_over, k) for k, c in enumerate(found)]
    hits.sort()
    return "".join("o" if h[2] else "u" for h in hits), tuple(h[3] for h in hits)


def crossing_sequence(points: NDArray[np.float64]) -> str:
    """The o/u string walked from points[0] to points[-1]; '' when the rope never crosses."""
    return _walk(crossings(points))[0]


def analyse(points: NDArray[np.float64]) -> Topology:
    found = crossings(points)
    sequence, walk = _walk(found)
    return Topology(crossings=found, sequence=sequence, walk=walk)


def simplify(seq: str) -> str:
    """Collapse runs of the same letter: 'uuoouu' -> 'uou'."""
    return "".join(letter for letter, _ in groupby(seq))


def is_overhand(seq: str) -> bool:
    """True when simplify(seq) is 'uououo', its reverse or its o/u flip (both 'ououou')."""
    return simplify(seq) in _OVERHAND_FORMS


def remove_kinks(walk: Sequence[int], seq: str) -> tuple[tuple[int, ...], str]:
    """Drop both visits of every crossing met twice in a row (a Reidemeister-I loop).

    Repeated until none is left, so a loop whose only crossings were kinks goes too.
    """
    if len(walk) != len(seq):
        raise ValueError(f"walk and seq must have the same length; got {len(walk)}, {len(seq)}")
    kept: list[tuple[int, str]] = []
    for hit in zip(walk, seq, strict=True):
        if kept and kept[-1][0] == hit[0]:
            kept.pop()
        else:
            kept.append(hit)
    return tuple(k for k, _ in kept), "".join(letter for _, letter in kept)


def is_trefoil_walk(walk: Sequence[int], seq: str) -> bool:
    """True when, kinks removed, the walk is the trefoil's Gauss code: three crossings met in
    the order a b c a b c (hit i pairs with hit i + 3) with alternating o/u letters."""
    core, letters = remove_kinks(walk, seq)
    return (
        len(core) == 6
        and len(set(core[:3])) == 3
        and core[:3] == core[3:]
        and is_overhand(letters)  # six letters, so this means strictly alternating
    )
