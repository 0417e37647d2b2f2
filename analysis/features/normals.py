"""Surface normals by PCA over a radius (open3d), oriented towards the camera."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

MIN_NEIGHBOURS = 3  # open3d's (and PCL's) minimum for a PCA normal, the point included


def estimate_normals(
    points: ArrayLike, radius: float, camera_position: ArrayLike
) -> NDArray[np.float64]:
    """Unit normals (N, 3): the smallest principal axis of the neighbours within `radius`
    of each point, flipped so it faces `camera_position` (as PCL's `NormalEstimation` with a
    search radius and a viewpoint). A point with fewer than 3 points within `radius` (itself
    included) has no surface to fit; its normal is the unit vector towards the camera
    (open3d would give it (0, 0, 1) and PCL NaN, neither invariant to moving the scene)."""
    import open3d as o3d  # heavy: imported on first use

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    camera = np.asarray(camera_position, dtype=np.float64).reshape(3)
    if radius <= 0:
        raise ValueError(f"normal radius must be > 0, got {radius}")
    if len(p) == 0:
        return np.zeros((0, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius))
    cloud.orient_normals_towards_camera_location(camera)
    normals = np.asarray(cloud.normals, dtype=np.float64).copy()
    counts = np.asarray(cKDTree(p).query_ball_point(p, radius, return_length=True))
    lonely = counts < MIN_NEIGHBOURS
    if lonely.any():
        towards = camera - p[lonely]
        lengths = np.linalg.norm(towards, axis=1, keepdims=True)
        normals[lonely] = np.divide(towards, lengths, out=np.zeros_like(towards), where=lengths > 0)
    return normals
