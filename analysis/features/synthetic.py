"""Synthetic steps for tests and benchmarks: a rope-like cloud on a table, an overhead
camera, one gripper reaching for the rope and moving, the other parked at home."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from knotlog.analysis.features.samples import StepSample, Trajectory

HOME = {"left": (-0.25, 0.55, 0.45), "right": (0.25, 0.55, 0.45)}
TOP_DOWN = Rotation.from_euler("x", 180, degrees=True)  # tool z pointing down
RATE_HZ = 60


def rope_cloud(rng: np.random.Generator, n_points: int = 1000) -> NDArray[np.float32]:
    """Points on the upper half of a 1 cm thick tube along a random smooth curve."""
    return _rope(rng, n_points)[0]


def _rope(
    rng: np.random.Generator, n_points: int
) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """The cloud and each point's position along the rope (0 at one end, 1 at the other)."""
    s = rng.uniform(0.0, 1.0, n_points)
    phase = rng.uniform(0, 2 * np.pi, 3)
    heading = sum(0.8 * np.sin((k + 1) * np.pi * s + phase[k]) for k in range(3))
    dt = 1.0 / 400
    grid = np.linspace(0.0, 1.0, 401)
    h = sum(0.8 * np.sin((k + 1) * np.pi * grid + phase[k]) for k in range(3))
    xy = np.cumsum(np.stack([np.cos(h), np.sin(h)], axis=1) * 0.8 * dt, axis=0)
    xy -= xy.mean(axis=0)
    centre = np.stack([np.interp(s, grid, xy[:, 0]), np.interp(s, grid, xy[:, 1])], axis=1)
    angle = rng.uniform(0, np.pi, n_points)
    normal = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    xy_pts = centre + 0.005 * np.cos(angle)[:, None] * normal
    z = 0.005 + 0.005 * np.sin(angle)
    return np.column_stack([xy_pts, z]).astype(np.float32), s


def reach_trajectory(
    rng: np.random.Generator, target: NDArray[np.float64], kind: int, duration_s: float = 1.5
) -> Trajectory:
    """From above `target` down to it, then a move whose direction depends on `kind`, then up."""
    n = int(duration_s * RATE_HZ)
    u = np.linspace(0.0, 1.0, n)
    direction = np.array([np.cos(kind * 2.1), np.sin(kind * 2.1), 0.0])
    start = target + [0.0, 0.0, 0.15]
    path = np.where(
        (u < 0.3)[:, None],
        start + (target - start) * (u / 0.3)[:, None],
        target + direction * 0.2 * np.clip((u - 0.3) / 0.5, 0, 1)[:, None],
    )
    path[:, 2] += 0.1 * np.clip((u - 0.8) / 0.2, 0, 1)
    path += rng.normal(scale=0.002, size=path.shape)
    yaw = Rotation.from_euler("z", rng.uniform(-0.3, 0.3) + kind * 0.5)
    quats = np.tile((yaw * TOP_DOWN).as_quat(), (n, 1))
    closed = (u > 0.3) & (u < 0.8)
    return Trajectory.from_arrays(np.arange(n) * (10**9 // RATE_HZ), path, quats, closed)


def parked(n: int, gripper: str) -> Trajectory:
    """A gripper that stays home for n samples."""
    quats = np.tile(TOP_DOWN.as_quat(), (n, 1))
    home = np.tile(np.asarray(HOME[gripper]), (n, 1))
    return Trajectory.from_arrays(np.arange(n) * (10**9 // RATE_HZ), home, quats, np.zeros(n))


def synthetic_step(seed: int, kind: int = 0, n_points: int = 1000) -> StepSample:
    """One step of class `kind` (0, 1, 2, ...): the right gripper grasps the rope near one
    end (kind 0), its middle (1) or its other end (2), then moves; the left is parked."""
    rng = np.random.default_rng(seed)
    points, along = _rope(rng, n_points)
    where = (0.05, 0.5, 0.95)[kind % 3] + rng.uniform(-0.04, 0.04)
    target = points[np.argmin(np.abs(along - where))].astype(np.float64)
    active = reach_trajectory(rng, target, kind)
    trajectories = {"left": parked(len(active), "left"), "right": active}
    return StepSample(points, np.array([0.0, 0.0, 1.0]), trajectories, seed, 0)
