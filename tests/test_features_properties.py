"""Property tests (hypothesis): invariance to a joint rigid motion, and locality of TSC."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from knotlog.analysis.features import (
    StepSample,
    TrajectoryOnly,
    TrajectoryShapeContext,
    VFHBaseline,
)
from knotlog.analysis.features.synthetic import synthetic_step

SEEDS = st.integers(0, 2**31 - 1)
rotations = st.builds(
    lambda seed: Rotation.random(random_state=seed).as_matrix(), st.integers(0, 2**32 - 1)
)
translations = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


def _float64(sample: StepSample) -> StepSample:
    points = sample.points_in_world.astype(np.float64)
    return StepSample(points, sample.camera_position, sample.trajectories)


@settings(max_examples=30, deadline=None)
@given(seed=SEEDS, kind=st.integers(0, 2), rotation=rotations, translation=translations)
def test_tsc_is_invariant_to_a_rigid_motion(
    seed: int, kind: int, rotation: NDArray[np.float64], translation: NDArray[np.float64]
) -> None:
    # float64 clouds: the motion itself then moves no point across a bin edge
    sample = _float64(synthetic_step(seed, kind, n_points=400))
    moved = sample.transformed(rotation, translation)
    for pooling in (None, "max", "mean"):
        tsc = TrajectoryShapeContext(T=4, pooling=pooling).fit([sample])
        before, after = tsc.transform([sample, moved])
        assert np.abs(before).sum() > 0
        np.testing.assert_allclose(after, before, rtol=1e-9, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS, kind=st.integers(0, 2), rotation=rotations, translation=translations)
def test_baseline_is_invariant_to_a_rigid_motion(
    seed: int, kind: int, rotation: NDArray[np.float64], translation: NDArray[np.float64]
) -> None:
    # float64 clouds, so the motion moves no neighbour across the normal radius (a float32
    # cloud is re-rounded after the motion, and a 9-point neighbourhood gaining a 10th
    # point does change a normal)
    sample = _float64(synthetic_step(seed, kind, n_points=400))
    moved = sample.transformed(rotation, translation)
    baseline = VFHBaseline().fit([sample])
    before, after = baseline.transform([sample, moved])
    # trajectory part: float tolerance
    np.testing.assert_allclose(after[308:], before[308:], rtol=1e-5, atol=1e-5)
    # VFH: computed in float32 as PCL does, so rounding the moved cloud may carry a point or
    # two across a bin edge (each hit is 100 / (N - 1)); nothing more may change
    hit = 100.0 / (len(sample.points_in_world) - 1)
    assert np.abs(after[:308] - before[:308]).sum() <= 8 * hit
    only = TrajectoryOnly().fit([sample]).transform([sample, moved])
    np.testing.assert_allclose(only[1], only[0], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(only[0], before[308:])


def _moved(sample: StepSample, which: NDArray[np.intp], offsets: NDArray[np.float64]) -> StepSample:
    points = sample.points_in_world.astype(np.float64).copy()
    points[which] += offsets
    return StepSample(points, sample.camera_position, sample.trajectories)


@settings(max_examples=40, deadline=None)
@given(
    seed=SEEDS,
    kind=st.integers(0, 2),
    # a piece of rope, not a few points: with 5 to 10 points moved, the density change
    # they cause around the far piece can outweigh them (seed 411289793, kind 1, 5 points,
    # 2.3 cm); from 20 on, 2,000 drawn examples held
    n_moved=st.integers(20, 60),
    distance=st.floats(0.005, 0.05),
    direction=st.integers(0, 2**32 - 1),
)
def test_tsc_changes_more_when_points_near_the_trajectory_move(
    seed: int, kind: int, n_moved: int, distance: float, direction: int
) -> None:
    """A piece of the rope shifted near the trajectories changes TSC more than a piece of the
    same number of points shifted by the same vector far from them."""
    sample = synthetic_step(seed, kind, n_points=800)
    points = sample.points_in_world.astype(np.float64)
    path = np.concatenate([t.positions for t in sample.trajectories.values()])
    to_path = np.linalg.norm(points[:, None, :] - path[None, :, :], axis=2).min(axis=1)
    order = np.argsort(to_path)
    near, far = order[:n_moved], order[-n_moved:]
    shift = Rotation.random(random_state=direction).apply([distance, 0.0, 0.0])
    tsc = TrajectoryShapeContext().fit([sample])
    base, moved_near, moved_far = tsc.transform(
        [sample, _moved(sample, near, shift), _moved(sample, far, shift)]
    )
    assert np.abs(moved_near - base).sum() > np.abs(moved_far - base).sum()
