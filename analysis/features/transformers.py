"""The three feature sets as scikit-learn transformers over `StepSample`s.

- `TrajectoryShapeContext`: the paper's trajectory shape context (section 2.1).
- `VFHBaseline`: VFH of the scene plus the trajectory part (section 2.2).
- `TrajectoryOnly`: the trajectory part alone (ablation).
- `PooledTrajectoryShapeContext`: TSC max-pooled over segments (ablation).

Layout, for `grippers=('left', 'right')`: every left block, then every right block. A
gripper the step has no samples of contributes zeros.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from analysis.features.base import StepFeatures, check_grippers, check_positive_int
from analysis.features.normals import estimate_normals
from analysis.features.samples import StepSample
from analysis.features.shape_context import ShapeContextBins, point_densities, shape_contexts
from analysis.features.trajectory import regular_indices, segment_members, trajectory_part
from analysis.features.vfh import N_BINS_F, N_BINS_VP, N_VFH, vfh

POOLINGS = (None, "max", "mean")


class TrajectoryShapeContext(StepFeatures):
    """Per gripper, T shape-context histograms (n_radial x n_elevation x n_azimuth bins)
    of the scene in the tool frame: at T poses at regular times (`pooling=None`), or the
    max / mean over every recorded pose of each of T equal-duration segments."""

    def __init__(
        self,
        *,
        T: int = 10,
        r_min: float = 0.01,
        r_max: float = 1.0,
        n_radial: int = 15,
        n_elevation: int = 11,
        n_azimuth: int = 12,
        density_radius: float = 0.02,
        pooling: str | None = None,
        grippers: tuple[str, ...] = ("left", "right"),
    ) -> None:
        self.T = T
        self.r_min = r_min
        self.r_max = r_max
        self.n_radial = n_radial
        self.n_elevation = n_elevation
        self.n_azimuth = n_azimuth
        self.density_radius = density_radius
        self.pooling = pooling
        self.grippers = grippers

    def _validate_params_(self) -> None:
        check_positive_int("T", self.T)
        for name in ("n_radial", "n_elevation", "n_azimuth"):
            check_positive_int(name, getattr(self, name))
        if self.pooling not in POOLINGS:
            raise ValueError(f"pooling must be one of {POOLINGS}, got {self.pooling!r}")
        if not self.density_radius > 0:
            raise ValueError(f"density_radius must be > 0, got {self.density_radius!r}")
        self.grippers_ = check_grippers(self.grippers)
        self.bins_ = ShapeContextBins(
            self.r_min, self.r_max, self.n_radial, self.n_elevation, self.n_azimuth
        )

    def _feature_names(self) -> list[str]:
        cells = [
            f"r{r}_e{e}_a{a}"
            for r in range(self.n_radial)
            for e in range(self.n_elevation)
            for a in range(self.n_azimuth)
        ]
        return [f"tsc_{g}_t{k}_{c}" for g in self.grippers_ for k in range(self.T) for c in cells]

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        points = sample.points_in_world
        densities = point_densities(points, self.density_radius)  # once per cloud
        out = np.zeros((len(self.grippers_), self.T, self.bins_.n_bins))
        frames, owners, segments = [], [], []  # every gripper's frames in one binning pass
        for g, name in enumerate(self.grippers_):
            traj = sample.trajectory(name)
            if traj is None:
                continue
            if self.pooling is None:
                index, segment = regular_indices(traj, self.T), np.arange(self.T)
            else:
                index, segment = segment_members(traj, self.T)
            frames.append((traj.rotations()[index], traj.positions[index]))
            owners.append(np.full(len(index), g))
            segments.append(segment)
        if not frames:
            return out.reshape(-1)
        rotations = np.concatenate([f[0] for f in frames])
        origins = np.concatenate([f[1] for f in frames])
        hist = shape_contexts(points, densities, rotations, origins, self.bins_)
        group = np.concatenate(owners) * self.T + np.concatenate(segments)  # sorted
        starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
        if self.pooling == "max":
            pooled = np.maximum.reduceat(hist, starts, axis=0)
        else:  # None (one frame per group) or mean
            pooled = (
                np.add.reduceat(hist, starts, axis=0) / np.diff(np.r_[starts, len(group)])[:, None]
            )
        out.reshape(-1, self.bins_.n_bins)[group[starts]] = pooled
        return out.reshape(-1)


class PooledTrajectoryShapeContext(TrajectoryShapeContext):
    """The pooling ablation: `TrajectoryShapeContext` with `pooling="max"` by default, so
    the index can hold it next to the paper's features as its own kind, `tsc_max`."""

    def __init__(
        self,
        *,
        T: int = 10,
        r_min: float = 0.01,
        r_max: float = 1.0,
        n_radial: int = 15,
        n_elevation: int = 11,
        n_azimuth: int = 12,
        density_radius: float = 0.02,
        pooling: str | None = "max",
        grippers: tuple[str, ...] = ("left", "right"),
    ) -> None:
        super().__init__(
            T=T,
            r_min=r_min,
            r_max=r_max,
            n_radial=n_radial,
            n_elevation=n_elevation,
            n_azimuth=n_azimuth,
            density_radius=density_radius,
            pooling=pooling,
            grippers=grippers,
        )


class TrajectoryOnly(StepFeatures):
    """Per gripper: its position at `n_deltas` regular times after the start minus its
    initial position, in the initial tool frame, and the distance from its initial position
    to the cloud's centroid (3 n_deltas + 1 values)."""

    def __init__(
        self, *, n_deltas: int = 10, grippers: tuple[str, ...] = ("left", "right")
    ) -> None:
        self.n_deltas = n_deltas
        self.grippers = grippers

    def _validate_params_(self) -> None:
        check_positive_int("n_deltas", self.n_deltas)
        self.grippers_ = check_grippers(self.grippers)

    def _feature_names(self) -> list[str]:
        names = []
        for g in self.grippers_:
            names += [
                f"traj_{g}_d{k}_{axis}" for k in range(1, self.n_deltas + 1) for axis in "xyz"
            ]
            names.append(f"traj_{g}_centroid_distance")
        return names

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        points = np.asarray(sample.points_in_world, dtype=np.float64)
        centroid = points.mean(axis=0) if len(points) else None
        parts = [
            trajectory_part(sample.trajectory(name), centroid, self.n_deltas)
            for name in self.grippers_
        ]
        return np.concatenate(parts)


class VFHBaseline(TrajectoryOnly):
    """The paper's baseline: the scene's 308-bin VFH (PCA normals over `normal_radius`,
    oriented towards the camera, which is also the VFH viewpoint), then the trajectory part."""

    def __init__(
        self,
        *,
        normal_radius: float = 0.012,
        n_deltas: int = 10,
        grippers: tuple[str, ...] = ("left", "right"),
    ) -> None:
        self.normal_radius = normal_radius
        super().__init__(n_deltas=n_deltas, grippers=grippers)

    def _validate_params_(self) -> None:
        if not self.normal_radius > 0:
            raise ValueError(f"normal_radius must be > 0, got {self.normal_radius!r}")
        super()._validate_params_()

    def _feature_names(self) -> list[str]:
        parts = [("f1", N_BINS_F), ("f2", N_BINS_F), ("f3", N_BINS_F), ("f4", N_BINS_F)]
        vfh_names = [f"vfh_{p}_{i}" for p, n in [*parts, ("vp", N_BINS_VP)] for i in range(n)]
        return vfh_names + super()._feature_names()

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        points = sample.points_in_world
        histogram = np.zeros(N_VFH)
        if len(points) >= 2:
            camera = sample.camera_position
            normals = estimate_normals(points, self.normal_radius, camera)
            histogram = vfh(points, normals, viewpoint=camera).astype(np.float64)
        return np.concatenate([histogram, super()._transform_one(sample)])
