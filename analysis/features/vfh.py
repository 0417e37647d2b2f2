"""The Viewpoint Feature Histogram exactly as PCL 1.13's `pcl::VFHEstimation` computes it
with its defaults (what `pcl_vfh_estimation` writes), quirks included.

308 floats: f1[45] | f2[45] | f3[45] | f4[45] | viewpoint[128]. The arithmetic follows
PCL's in float32 (Eigen's 4-float dot products sum (x0 + x2) + (x1 + x3)), and histogram
values are accumulated hit by hit in float32 as PCL does, so the result is PCL's to the bit
apart from the last-ulp differences of `atan2f`/`acosf` (which only matter for a value
sitting exactly on a bin edge).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

N_BINS_F = 45  # f1, f2, f3, f4
N_BINS_VP = 128
N_VFH = 4 * N_BINS_F + N_BINS_VP  # 308

F32 = np.float32
_D_PI = float(F32(1.0) / (F32(2.0) * F32(np.pi)))  # PCL's d_pi_, a float


def _dot(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    """Row-wise 3-vector dot product in Eigen's SSE order for a 4-vector with w = 0."""
    p = a * b
    out: NDArray[np.float32] = (p[..., 0] + p[..., 2]) + (p[..., 1] + F32(0.0))
    return out


def _cross(a: NDArray[np.float32], b: NDArray[np.float32]) -> NDArray[np.float32]:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    out: NDArray[np.float32] = np.stack(
        [ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1
    )
    return out


def _sequential_mean(values: NDArray[np.float32]) -> NDArray[np.float32]:
    """Column means summed one row after another in float32, as PCL's loops do."""
    total = np.cumsum(values, axis=0, dtype=F32)[-1]
    mean: NDArray[np.float32] = (total / F32(len(values))).astype(F32)
    return mean


def _accumulate(bins: NDArray[np.intp], n_bins: int, incr: np.float32) -> NDArray[np.float32]:
    """A histogram whose every hit adds `incr` in float32, one hit after another."""
    counts = np.bincount(bins, minlength=n_bins)
    running = np.concatenate([[F32(0.0)], np.cumsum(np.full(counts.max(), incr, dtype=F32))])
    return running[counts].astype(F32)


def _bin(values: NDArray[np.float64], n_bins: int) -> NDArray[np.intp]:
    return np.clip(np.floor(values).astype(np.intp), 0, n_bins - 1)


def pair_features(
    p1: NDArray[np.float32],
    n1: NDArray[np.float32],
    p2: NDArray[np.float32],
    n2: NDArray[np.float32],
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_]]:
    """PCL's `computePairFeatures` of (p1, n1) against each row of (p2, n2): f1, f2, f3, ok."""
    d = (p2 - p1).astype(F32)
    f4 = np.sqrt(_dot(d, d))
    ok = f4 != 0
    f4 = np.where(ok, f4, F32(1.0))
    angle1 = _dot(np.broadcast_to(n1, d.shape), d) / f4
    angle2 = _dot(n2, d) / f4
    swap = np.arccos(np.abs(angle1)) > np.arccos(np.abs(angle2))
    u = np.where(swap[:, None], n2, n1)
    other = np.where(swap[:, None], n1, n2)
    d = np.where(swap[:, None], -d, d)
    f3 = np.where(swap, -angle2, angle1)
    v = _cross(d, u)
    v_norm = np.sqrt(_dot(v, v))
    ok &= v_norm != 0
    v = (v / np.where(v_norm != 0, v_norm, F32(1.0))[:, None]).astype(F32)
    w = _cross(u, v)
    f2 = _dot(v, other)
    f1 = np.arctan2(_dot(w, other), _dot(u, other))
    return f1.astype(F32), f2.astype(F32), f3.astype(F32), ok


def vfh(
    points: ArrayLike, normals: ArrayLike, viewpoint: Sequence[float] | ArrayLike = (0, 0, 0)
) -> NDArray[np.float32]:
    """The 308-bin VFH of a cloud (N, 3) with its normals (N, 3), seen from `viewpoint`."""
    p = np.asarray(points, dtype=F32).reshape(-1, 3)
    n = np.asarray(normals, dtype=F32).reshape(-1, 3)
    if len(p) != len(n) or len(p) < 2:
        raise ValueError(f"vfh needs >= 2 points with one normal each, got {len(p)}, {len(n)}")
    centroid = _sequential_mean(p)
    normal_centroid = _sequential_mean(n)  # not renormalised
    f1, f2, f3, ok = pair_features(centroid, normal_centroid, p, n)
    incr_f = F32(100.0) / F32(len(p) - 1)
    parts = [
        _accumulate(
            _bin(N_BINS_F * ((f[ok].astype(np.float64) + np.pi) * _D_PI), N_BINS_F),
            N_BINS_F,
            incr_f,
        )
        for f in (f1, f2, f3)
    ]
    parts.append(np.zeros(N_BINS_F, dtype=F32))  # f4: size_component_ is false by default
    # Viewpoint: PCL normalises the 4-vector (vp - c, 0 - 1), so w = -1 joins the norm.
    d_vp = np.append(np.asarray(viewpoint, dtype=F32) - centroid, F32(-1.0)).astype(F32)
    sq = (d_vp[0] * d_vp[0] + d_vp[2] * d_vp[2]) + (d_vp[1] * d_vp[1] + d_vp[3] * d_vp[3])
    direction = (d_vp / np.sqrt(sq))[:3].astype(F32)
    alpha = (_dot(n, np.broadcast_to(direction, n.shape)).astype(np.float64) + 1.0) * 0.5
    incr_vp = F32(100.0 / len(p))
    parts.append(_accumulate(_bin(alpha * N_BINS_VP, N_BINS_VP), N_BINS_VP, incr_vp))
    return np.concatenate(parts).astype(F32)
