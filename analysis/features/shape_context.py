"""3D shape context histograms around given frames (Frome et al. 2004, PCL's convention).

Bins: `n_radial` log-spaced shells between r_min and r_max (points nearer than r_min join
the first shell, points at r_max or beyond are left out), `n_elevation` bins of the polar
angle from the frame's +z axis over [0, pi], `n_azimuth` bins of the angle from +x about +z
over [0, 2 pi). Flat bin index: (radial * n_elevation + elevation) * n_azimuth + azimuth.
A point q adds 1 / (rho_q * cbrt(V_bin)), rho_q the number of cloud points within the
density radius of q (q included), V_bin the bin's volume.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.floating[Any]]


@dataclass(frozen=True)
class ShapeContextBins:
    r_min: float = 0.01
    r_max: float = 1.0
    n_radial: int = 15
    n_elevation: int = 11
    n_azimuth: int = 12

    def __post_init__(self) -> None:
        if not 0 < self.r_min < self.r_max:
            raise ValueError(f"need 0 < r_min < r_max, got {self.r_min}, {self.r_max}")
        if min(self.n_radial, self.n_elevation, self.n_azimuth) < 1:
            raise ValueError("every bin count must be >= 1")

    @property
    def n_bins(self) -> int:
        return self.n_radial * self.n_elevation * self.n_azimuth

    def radial_edges(self) -> NDArray[np.float64]:
        """r_j = exp(ln r_min + (j / J) ln(r_max / r_min)), j = 0..J."""
        j = np.arange(self.n_radial + 1) / self.n_radial
        edges: NDArray[np.float64] = np.exp(
            np.log(self.r_min) + j * np.log(self.r_max / self.r_min)
        )
        return edges

    def volumes(self) -> NDArray[np.float64]:
        """Bin volumes (n_radial, n_elevation, n_azimuth): dphi (cos t_k - cos t_k+1) dr^3 / 3."""
        r = self.radial_edges()
        shell = (r[1:] ** 3 - r[:-1] ** 3) / 3.0
        cos_t = np.cos(np.linspace(0.0, np.pi, self.n_elevation + 1))
        band = cos_t[:-1] - cos_t[1:]
        dphi = 2.0 * np.pi / self.n_azimuth
        volumes: NDArray[np.float64] = shell[:, None, None] * band[None, :, None] * dphi
        return np.repeat(volumes, self.n_azimuth, axis=2)

    def bin_indices(self, local: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """Flat bin index of each point (..., 3) given in the frame, and whether it is in range."""
        x, y, z = local[..., 0], local[..., 1], local[..., 2]
        r = np.sqrt(x * x + y * y + z * z)
        inside = r < self.r_max
        log_ratio = np.log(self.r_max / self.r_min)
        with np.errstate(divide="ignore"):
            radial = np.floor(self.n_radial * np.log(r / self.r_min) / log_ratio)
        radial = np.clip(radial, 0, self.n_radial - 1).astype(np.intp)
        cos_t = np.divide(z, r, out=np.ones_like(r), where=r > 0)
        theta = np.arccos(np.clip(cos_t, -1.0, 1.0))
        elevation = np.minimum(
            (theta * (self.n_elevation / np.pi)).astype(np.intp), self.n_elevation - 1
        )
        phi = np.mod(np.arctan2(y, x), 2.0 * np.pi)
        azimuth = np.minimum(
            (phi * (self.n_azimuth / (2.0 * np.pi))).astype(np.intp), self.n_azimuth - 1
        )
        return (radial * self.n_elevation + elevation) * self.n_azimuth + azimuth, inside


def point_densities(points: FloatArray, radius: float) -> NDArray[np.int64]:
    """rho: for each point, the number of points within `radius` of it (itself included),
    from one KD-tree query over the whole cloud."""
    if radius <= 0:
        raise ValueError(f"density radius must be > 0, got {radius}")
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    counts = cKDTree(p).query_ball_point(p, radius, return_length=True)
    return np.asarray(counts, dtype=np.int64)


def shape_contexts(
    points: FloatArray,
    densities: NDArray[np.int64],
    rotations: FloatArray,
    origins: FloatArray,
    bins: ShapeContextBins,
) -> NDArray[np.float64]:
    """One histogram (P, n_bins) per frame: frame k maps local x to rotations[k] @ x +
    origins[k] in the cloud's frame, so a point p is seen at rotations[k].T @ (p - origins[k])."""
    p = np.asarray(points, dtype=np.float64)
    rot = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    org = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    n_frames = len(rot)
    if len(p) == 0 or n_frames == 0:
        return np.zeros((n_frames, bins.n_bins))
    # Row form of R^T (p - o): (p - o) @ R, for every frame at once: (P, N, 3).
    local = np.matmul(p[None, :, :] - org[:, None, :], rot)
    flat, inside = bins.bin_indices(local)
    inv_cbrt_volume = 1.0 / np.cbrt(bins.volumes().reshape(-1))
    weights = inv_cbrt_volume[flat] / densities.astype(np.float64)[None, :]
    flat += (np.arange(n_frames) * bins.n_bins)[:, None]
    hist = np.bincount(flat[inside], weights=weights[inside], minlength=n_frames * bins.n_bins)
    return hist.astype(np.float64).reshape(n_frames, bins.n_bins)
