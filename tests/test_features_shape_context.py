"""The 3D shape-context bins and weights (Frome et al. 2004, PCL's convention)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from knotlog.analysis.features import ShapeContextBins, point_densities, shape_contexts

IDENTITY = np.eye(3)[None]
ORIGIN = np.zeros((1, 3))


@given(
    r_min=st.floats(1e-3, 0.5),
    ratio=st.floats(1.01, 1e3),
    n_radial=st.integers(1, 20),
    n_elevation=st.integers(1, 20),
    n_azimuth=st.integers(1, 20),
)
def test_bin_volumes_sum_to_the_shell(
    r_min: float, ratio: float, n_radial: int, n_elevation: int, n_azimuth: int
) -> None:
    bins = ShapeContextBins(r_min, r_min * ratio, n_radial, n_elevation, n_azimuth)
    volumes = bins.volumes()
    assert volumes.shape == (n_radial, n_elevation, n_azimuth)
    assert np.all(volumes > 0)
    shell = 4.0 / 3.0 * np.pi * (bins.r_max**3 - bins.r_min**3)
    assert volumes.sum() == pytest.approx(shell, rel=1e-9)


def test_defaults_have_1980_bins_with_log_radial_edges() -> None:
    bins = ShapeContextBins()
    assert bins.n_bins == 15 * 11 * 12 == 1980
    edges = bins.radial_edges()
    assert edges[0] == pytest.approx(bins.r_min) and edges[-1] == pytest.approx(bins.r_max)
    np.testing.assert_allclose(edges[1:] / edges[:-1], (bins.r_max / bins.r_min) ** (1 / 15))


def _index(bins: ShapeContextBins, point: tuple[float, float, float]) -> tuple[int, bool]:
    flat, inside = bins.bin_indices(np.array([point], dtype=np.float64))
    return int(flat[0]), bool(inside[0])


def test_bin_indices() -> None:
    bins = ShapeContextBins(r_min=0.01, r_max=1.0, n_radial=2, n_elevation=2, n_azimuth=4)
    # radial edges 0.01, 0.1, 1.0; elevation from +z; azimuth from +x about +z
    assert _index(bins, (0.0, 0.0, 0.0)) == (0, True)  # nearer than r_min: first shell
    assert _index(bins, (0.001, 0.0, 0.001)) == (0, True)
    assert _index(bins, (0.5, 0.0, 0.001)) == ((1 * 2 + 0) * 4 + 0, True)
    assert _index(bins, (0.0, 0.05, -0.001)) == ((0 * 2 + 1) * 4 + 1, True)
    assert _index(bins, (-0.05, -0.001, 0.01)) == ((0 * 2 + 0) * 4 + 2, True)
    assert _index(bins, (0.0, -0.5, -0.3)) == ((1 * 2 + 1) * 4 + 3, True)
    assert _index(bins, (1.0, 0.0, 0.0))[1] is False  # r_max and beyond are left out


def test_weights_are_one_over_density_times_cube_root_of_volume() -> None:
    bins = ShapeContextBins(r_min=0.01, r_max=1.0, n_radial=2, n_elevation=2, n_azimuth=4)
    points = np.array([[0.5, 0.0, 0.001], [0.5, 0.01, 0.001], [0.0, 0.05, -0.001]])
    densities = point_densities(points, radius=0.02)
    assert densities.tolist() == [2, 2, 1]
    hist = shape_contexts(points, densities, IDENTITY, ORIGIN, bins)[0]
    volumes = bins.volumes().reshape(-1)
    expected = np.zeros(bins.n_bins)
    expected[8] = 2 * 1 / (2 * np.cbrt(volumes[8]))
    expected[5] = 1 / (1 * np.cbrt(volumes[5]))
    np.testing.assert_allclose(hist, expected)


def test_frames_see_points_through_the_inverse_pose() -> None:
    bins = ShapeContextBins(r_min=0.01, r_max=1.0, n_radial=2, n_elevation=2, n_azimuth=4)
    point = np.array([[1.0, 1.5, 0.0]])
    # frame at (1, 1, 0) rotated 90 degrees about z: world +y is the frame's +x
    rotation = np.array([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    hist = shape_contexts(
        point, np.ones(1, dtype=np.int64), rotation, np.array([[1.0, 1.0, 0.0]]), bins
    )
    flat, _ = bins.bin_indices(np.array([[0.5, 0.0, 0.0]]))
    assert np.flatnonzero(hist[0]).tolist() == [int(flat[0])]


def test_empty_cloud_and_no_frames() -> None:
    bins = ShapeContextBins()
    empty = np.zeros((0, 3))
    assert shape_contexts(empty, point_densities(empty, 0.02), IDENTITY, ORIGIN, bins).shape == (
        1,
        1980,
    )
    cloud = np.ones((4, 3))
    out = shape_contexts(cloud, point_densities(cloud, 0.02), np.zeros((0, 3, 3)), empty, bins)
    assert out.shape == (0, 1980)


def test_bad_bins_are_refused() -> None:
    with pytest.raises(ValueError, match="r_min < r_max"):
        ShapeContextBins(r_min=0.5, r_max=0.1)
    with pytest.raises(ValueError, match=">= 1"):
        ShapeContextBins(n_azimuth=0)
    with pytest.raises(ValueError, match="density radius"):
        point_densities(np.zeros((3, 3)), 0.0)


@pytest.mark.parametrize("pooling", [None, "max", "mean"])
def test_densities_are_computed_once_per_cloud(
    monkeypatch: pytest.MonkeyPatch, pooling: str | None
) -> None:
    from knotlog.analysis.features import TrajectoryShapeContext, transformers
    from knotlog.analysis.features.synthetic import synthetic_step

    calls: list[int] = []
    real = point_densities

    def counting(points: np.ndarray[Any, Any], radius: float) -> np.ndarray[Any, Any]:
        calls.append(len(points))
        return real(points, radius)

    monkeypatch.setattr(transformers, "point_densities", counting)
    steps = [synthetic_step(seed, n_points=200) for seed in range(3)]
    TrajectoryShapeContext(pooling=pooling).fit_transform(steps)  # 2 grippers x many poses
    assert calls == [200, 200, 200]
