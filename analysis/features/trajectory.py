"""Choosing poses along a trajectory, and the baseline's trajectory features.

A trajectory of duration L is read at regular times: T poses at t0 + k L / (T - 1),
k = 0..T-1 (the recorded sample nearest each), and, for pooling, T segments of equal
duration [t0 + k L / T, t0 + (k + 1) L / T) holding every recorded sample.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.features.samples import Trajectory

FloatArray = NDArray[np.floating[Any]]


def nearest_samples(times_ns: NDArray[np.int64], targets: FloatArray) -> NDArray[np.intp]:
    """Index of the sample nearest each target time (the earlier one on a tie)."""
    t = times_ns.astype(np.float64)
    if len(t) < 2:
        return np.zeros(len(targets), dtype=np.intp)
    right = np.clip(np.searchsorted(t, targets), 1, len(t) - 1)
    left = right - 1
    pick_right = (t[right] - targets) < (targets - t[left])
    return np.where(pick_right, right, left).astype(np.intp)


def regular_indices(traj: Trajectory, n: int) -> NDArray[np.intp]:
    """The samples nearest n regular times from the first sample to the last."""
    t = traj.times_ns.astype(np.float64)
    return nearest_samples(traj.times_ns, np.linspace(t[0], t[-1], n))


def segment_members(traj: Trajectory, n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Samples grouped into n equal-duration segments: (sample index, segment) pairs sorted
    by segment. A segment no sample falls in gets the sample nearest its middle."""
    t = traj.times_ns.astype(np.float64)
    span = t[-1] - t[0]
    if span <= 0:
        seg = np.zeros(len(t), dtype=np.intp)
    else:
        seg = np.minimum(np.floor(n * (t - t[0]) / span), n - 1).astype(np.intp)
    missing = np.setdiff1d(np.arange(n), seg)
    middles = t[0] + (missing + 0.5) * span / n
    index = np.concatenate([np.arange(len(t)), nearest_samples(traj.times_ns, middles)])
    segment = np.concatenate([seg, missing])
    order = np.argsort(segment, kind="stable")
    return index[order].astype(np.intp), segment[order].astype(np.intp)


def position_deltas(traj: Trajectory, n_deltas: int) -> NDArray[np.float64]:
    """p(t_k) - p(t_0) in the initial tool frame, at n_deltas regular times after the start
    (the last at the trajectory's end): (n_deltas, 3)."""
    chosen = regular_indices(traj, n_deltas + 1)
    r0 = traj.rotations()[chosen[0]]
    deltas: NDArray[np.float64] = (traj.positions[chosen[1:]] - traj.positions[chosen[0]]) @ r0
    return deltas


def trajectory_part(
    traj: Trajectory | None, centroid: FloatArray | None, n_deltas: int
) -> NDArray[np.float64]:
    """The baseline's features of one gripper: position deltas (3 n_deltas) and the distance
    from the initial position to the cloud's centroid (0 with no cloud); zeros when there is
    no trajectory."""
    if traj is None:
        return np.zeros(3 * n_deltas + 1)
    distance = 0.0
    if centroid is not None:
        distance = float(np.linalg.norm(traj.positions[0] - centroid))
    return np.append(position_deltas(traj, n_deltas).reshape(-1), distance)
