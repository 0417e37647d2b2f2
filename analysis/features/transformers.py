"""The feature sets as scikit-learn transformers over `StepSample`s.

- `TrajectoryShapeContext`: the paper's trajectory shape context (section 2.1); with
  `pooling="max"`, TSC max-pooled over segments (the `tsc_max` ablation).
- `VFHBaseline`: VFH of the scene plus the trajectory part (section 2.2).
- `TrajectoryOnly`: the trajectory part alone (ablation).

The feature kinds of the index, the CLI and model files are these classes with parameters,
in one registry (`knotlog.analysis.feature_kinds`).

Layout, for `grippers=('left', 'right')`: every left block, then every right block. A
gripper the step has no samples of contributes zeros.

Each class's `_parameter_ranges` is the documented range of its parameters (lengths in
metres); `fit` refuses a value outside it, and a parameter set whose step would take more
than `constraints.MAX_STEP_BYTES`, in one line (`knotlog.analysis.features.constraints`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.constraints import Choices, Integers, Names, Range, Reals
from knotlog.analysis.features.normals import estimate_normals
from knotlog.analysis.features.samples import StepSample
from knotlog.analysis.features.shape_context import (
    ShapeContextBins,
    point_densities,
    shape_contexts,
)
from knotlog.analysis.features.trajectory import regular_indices, segment_members, trajectory_part
from knotlog.analysis.features.vfh import N_BINS_F, N_BINS_VP, N_VFH, vfh

POOLINGS = (None, "max", "mean")
COUNT = Integers(1, 1000)  # T, bins per axis, deltas: 1000 poses is 17 s at 60 Hz
LENGTH = Reals(1e-6, 10.0)  # radii, in metres: a micrometre to ten times the table
GRIPPERS = Names(max_count=8, max_length=64)
# Frames are binned a chunk at a time so that the (frame, point) temporaries of
# `shape_contexts` (about PAIR_BYTES each, measured) and the frames' histograms stay
# within WORK_BYTES whatever T, the pooling (every recorded pose) and the cloud's size.
WORK_BYTES = 64 << 20
PAIR_BYTES, FRAME_BIN_BYTES = 96, 24


class TrajectoryShapeContext(StepFeatures):
    """Per gripper, T shape-context histograms (n_radial x n_elevation x n_azimuth bins)
    of the scene in the tool frame: at T poses at regular times (`pooling=None`), or the
    max / mean over every recorded pose of each of T equal-duration segments."""

    _parameter_ranges: ClassVar[dict[str, Range]] = {
        "T": COUNT,
        "r_min": LENGTH,
        "r_max": LENGTH,  # and r_min < r_max
        "n_radial": COUNT,
        "n_elevation": COUNT,
        "n_azimuth": COUNT,
        "density_radius": LENGTH,
        "pooling": Choices(POOLINGS),
        "grippers": GRIPPERS,
    }
    _sizing = ("T", "n_radial", "n_elevation", "n_azimuth", "grippers")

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
        self.grippers_ = tuple(self.grippers)
        self.bins_ = ShapeContextBins(
            self.r_min, self.r_max, self.n_radial, self.n_elevation, self.n_azimuth
        )

    def _n_values(self) -> int:
        return len(self.grippers_) * self.T * self.bins_.n_bins

    def unit_blocks(self, kind: str, n_features: int) -> list[tuple[str, int, int]]:
        """One histogram block per gripper (the layout: every left block, then right)."""
        grippers = tuple(self.grippers)
        size = n_features // max(len(grippers), 1)
        return [(f"tsc_{g}", i * size, (i + 1) * size) for i, g in enumerate(grippers)]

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
        n_bins = self.bins_.n_bins
        out = np.zeros((len(self.grippers_) * self.T, n_bins))  # (gripper, t) rows
        frames, groups = [], []  # every gripper's frames, binned together
        for g, name in enumerate(self.grippers_):
            traj = sample.trajectory(name)
            if traj is None:
                continue
            if self.pooling is None:
                index, segment = regular_indices(traj, self.T), np.arange(self.T)
            else:
                index, segment = segment_members(traj, self.T)
            frames.append((traj.rotations()[index], traj.positions[index]))
            groups.append(g * self.T + segment)
        if not frames:
            return out.reshape(-1)
        rotations = np.concatenate([f[0] for f in frames])
        origins = np.concatenate([f[1] for f in frames])
        group = np.concatenate(groups)
        # Pooled frame by frame in frame order (ufunc.at), so the chunks change nothing.
        pool = np.maximum.at if self.pooling == "max" else np.add.at
        chunk = max(1, WORK_BYTES // (len(points) * PAIR_BYTES + n_bins * FRAME_BIN_BYTES))
        for first in range(0, len(group), chunk):
            part = slice(first, first + chunk)
            hist = shape_contexts(points, densities, rotations[part], origins[part], self.bins_)
            pool(out, group[part], hist)
        if self.pooling == "mean":
            out /= np.maximum(np.bincount(group, minlength=len(out)), 1)[:, None]
        return out.reshape(-1)


class TrajectoryOnly(StepFeatures):
    """Per gripper: its position at `n_deltas` regular times after the start minus its
    initial position, in the initial tool frame, and the distance from its initial position
    to the cloud's centroid (3 n_deltas + 1 values)."""

    _parameter_ranges: ClassVar[dict[str, Range]] = {"n_deltas": COUNT, "grippers": GRIPPERS}
    _sizing = ("n_deltas", "grippers")

    def __init__(
        self, *, n_deltas: int = 10, grippers: tuple[str, ...] = ("left", "right")
    ) -> None:
        self.n_deltas = n_deltas
        self.grippers = grippers

    def _validate_params_(self) -> None:
        self.grippers_ = tuple(self.grippers)

    def _n_values(self) -> int:
        return len(self.grippers_) * (3 * self.n_deltas + 1)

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

    _parameter_ranges: ClassVar[dict[str, Range]] = {
        "normal_radius": LENGTH,
        **TrajectoryOnly._parameter_ranges,
    }

    def __init__(
        self,
        *,
        normal_radius: float = 0.012,
        n_deltas: int = 10,
        grippers: tuple[str, ...] = ("left", "right"),
    ) -> None:
        self.normal_radius = normal_radius
        super().__init__(n_deltas=n_deltas, grippers=grippers)

    def _n_values(self) -> int:
        return N_VFH + super()._n_values()

    def _feature_names(self) -> list[str]:
        parts = [("f1", N_BINS_F), ("f2", N_BINS_F), ("f3", N_BINS_F), ("f4", N_BINS_F)]
        vfh_names = [f"vfh_{p}_{i}" for p, n in [*parts, ("vp", N_BINS_VP)] for i in range(n)]
        return vfh_names + super()._feature_names()

    def unit_blocks(self, kind: str, n_features: int) -> list[tuple[str, int, int]]:
        """The VFH histogram, then the trajectory part (metres)."""
        return [("vfh", 0, N_VFH), ("traj", N_VFH, n_features)]

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        points = sample.points_in_world
        histogram = np.zeros(N_VFH)
        if len(points) >= 2:
            camera = sample.camera_position
            normals = estimate_normals(points, self.normal_radius, camera)
            histogram = vfh(points, normals, viewpoint=camera).astype(np.float64)
        return np.concatenate([histogram, super()._transform_one(sample)])
