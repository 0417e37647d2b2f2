"""Rigid poses: a position and an xyzw quaternion, as pybullet and Foxglove store them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# Tool frame convention: z is the approach direction (palm -> fingertips), y the jaw axis.
# A top-down grasp therefore has z pointing at the table.
TOP_DOWN = Rotation.from_euler("x", np.pi)


@dataclass(frozen=True)
class Pose:
    position: Vec3
    orientation: Quat = (0.0, 0.0, 0.0, 1.0)

    @classmethod
    def from_matrix(cls, matrix: NDArray[np.float64]) -> Pose:
        quat = Rotation.from_matrix(matrix[:3, :3]).as_quat()
        return cls(_vec3(matrix[:3, 3]), _quat(quat))

    @classmethod
    def top_down(cls, position: NDArray[np.float64] | Vec3, yaw_rad: float) -> Pose:
        """Tool pointing down at the table, jaw axis turned by yaw about world z."""
        rotation = Rotation.from_euler("z", yaw_rad) * TOP_DOWN
        return cls(_vec3(np.asarray(position, dtype=np.float64)), _quat(rotation.as_quat()))

    def matrix(self) -> NDArray[np.float64]:
        out = np.eye(4)
        out[:3, :3] = Rotation.from_quat(self.orientation).as_matrix()
        out[:3, 3] = self.position
        return out

    def inverse(self) -> Pose:
        return Pose.from_matrix(np.asarray(np.linalg.inv(self.matrix()), dtype=np.float64))

    def transform_points(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Points given in this pose's frame, expressed in its parent frame."""
        rot = Rotation.from_quat(self.orientation).as_matrix()
        return np.asarray(points @ rot.T + np.asarray(self.position), dtype=np.float64)


def _vec3(v: NDArray[np.float64]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _quat(q: NDArray[np.float64]) -> Quat:
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
