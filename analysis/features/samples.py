"""What the features are computed from: one step's scene cloud, camera and trajectories."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.floating[Any]]


@dataclass(frozen=True)
class Trajectory:
    """One gripper's tool-frame poses in world during a step, oldest first."""

    times_ns: NDArray[np.int64]  # (T,)
    positions: NDArray[np.float64]  # (T, 3)
    quaternions: NDArray[np.float64]  # (T, 4), x y z w
    closed: NDArray[np.bool_]  # (T,)

    def __post_init__(self) -> None:
        n = len(self.times_ns)
        shapes = {
            "times_ns": (np.shape(self.times_ns), (n,)),
            "positions": (np.shape(self.positions), (n, 3)),
            "quaternions": (np.shape(self.quaternions), (n, 4)),
            "closed": (np.shape(self.closed), (n,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"trajectory {name} has shape {got}, expected {want}")

    @classmethod
    def from_arrays(
        cls, times_ns: ArrayLike, positions: ArrayLike, quaternions: ArrayLike, closed: ArrayLike
    ) -> Trajectory:
        return cls(
            np.asarray(times_ns, dtype=np.int64).reshape(-1),
            np.asarray(positions, dtype=np.float64).reshape(-1, 3),
            np.asarray(quaternions, dtype=np.float64).reshape(-1, 4),
            np.asarray(closed, dtype=np.bool_).reshape(-1),
        )

    def __len__(self) -> int:
        return len(self.times_ns)

    def rotations(self) -> NDArray[np.float64]:
        """Rotation matrices (T, 3, 3), tool frame to world."""
        matrices: NDArray[np.float64] = Rotation.from_quat(self.quaternions).as_matrix()
        return matrices.reshape(-1, 3, 3)

    def transformed(self, rotation: FloatArray, translation: FloatArray) -> Trajectory:
        """This trajectory after the rigid motion x -> rotation @ x + translation."""
        r = Rotation.from_matrix(rotation)
        quats = (r * Rotation.from_quat(self.quaternions)).as_quat()
        return Trajectory(
            self.times_ns, self.positions @ rotation.T + translation, quats, self.closed
        )


@dataclass(frozen=True)
class StepSample:
    """One step: the scene cloud the planner saw (world frame), the camera's position in
    world, and each gripper's trajectory. Clouds are float32 as logged; float64 is kept."""

    points_in_world: FloatArray  # (N, 3)
    camera_position: NDArray[np.float64]  # (3,), world
    trajectories: Mapping[str, Trajectory] = field(default_factory=dict)
    episode: int | None = None
    step: int | None = None

    def __post_init__(self) -> None:
        if self.points_in_world.ndim != 2 or self.points_in_world.shape[1] != 3:
            raise ValueError(f"points_in_world has shape {self.points_in_world.shape}")
        if np.shape(self.camera_position) != (3,):
            raise ValueError(f"camera_position has shape {np.shape(self.camera_position)}")

    def trajectory(self, gripper: str) -> Trajectory | None:
        """The gripper's trajectory, or None when the step has no samples of it."""
        found = self.trajectories.get(gripper)
        return found if found is not None and len(found) > 0 else None

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> StepSample:
        """The same step after one rigid motion of cloud, camera and trajectories together."""
        r = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        points = (self.points_in_world @ r.T + t).astype(self.points_in_world.dtype)
        return StepSample(
            points,
            r @ self.camera_position + t,
            {name: traj.transformed(r, t) for name, traj in self.trajectories.items()},
            self.episode,
            self.step,
        )
