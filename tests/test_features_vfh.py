"""`knotlog.analysis.features.vfh` against PCL 1.13's `pcl_vfh_estimation`, bin for bin."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from knotlog.analysis.features import estimate_normals, vfh
from knotlog.analysis.features.pcl import pcl_vfh, vfh_tool
from knotlog.analysis.features.synthetic import rope_cloud
from knotlog.analysis.features.vfh import N_BINS_F, N_VFH

needs_pcl = pytest.mark.skipif(
    vfh_tool() is None,
    reason="pcl_vfh_estimation is not installed (Debian pcl-tools; .ci/setup installs it)",
)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


def _clouds() -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    rng = np.random.default_rng(5)
    blob = rng.normal(size=(2000, 3)) * [0.3, 0.2, 0.05] + [0.1, 0.2, 1.0]
    rope = rope_cloud(rng, 1500).astype(np.float64) + [0.0, 0.0, -1.0]  # 1 m below the camera
    sphere = _unit(rng.normal(size=(800, 3))) * 0.1 + [0.2, -0.1, 0.7]
    plane = np.column_stack([rng.uniform(-0.2, 0.2, (600, 2)), np.full(600, 0.9)])
    return {
        "blob, random normals": (blob, _unit(rng.normal(size=blob.shape))),
        "rope, PCA normals": (rope, estimate_normals(rope, 0.012, (0.0, 0.0, 0.0))),
        "sphere, PCA normals": (sphere, estimate_normals(sphere, 0.03, (0.0, 0.0, 0.0))),
        "plane, exact normals": (plane, np.tile([0.0, 0.0, -1.0], (600, 1))),
        "ten points": (blob[:10], _unit(rng.normal(size=(10, 3)))),
    }


CLOUDS = _clouds()


@needs_pcl
@pytest.mark.parametrize("name", list(CLOUDS))
def test_vfh_equals_pcl_bin_for_bin(name: str) -> None:
    points, normals = CLOUDS[name]
    reference = pcl_vfh(points, normals).values
    ours = vfh(points, normals)
    assert ours.shape == (N_VFH,) and ours.dtype == np.float32
    np.testing.assert_allclose(ours, reference, rtol=0, atol=1e-3)


def test_vfh_layout_and_quirks() -> None:
    points, normals = CLOUDS["blob, random normals"]
    h = vfh(points, normals).astype(np.float64)
    f1, f2, f3, f4, vp = np.split(h, [45, 90, 135, 180])
    n = len(points)
    for f in (f1, f2, f3):
        assert f.sum() == pytest.approx(100.0 * n / (n - 1), rel=1e-4)
    for f in (f2, f3):  # values in [-1, 1] binned over [-pi, pi]: bins 15..29 only
        assert np.all(f[:15] == 0) and np.all(f[30:] == 0)
    assert np.all(f4 == 0)  # size_component_ is false by default
    assert vp.sum() == pytest.approx(100.0, rel=1e-4)
    assert len(f1) == N_BINS_F


def test_vfh_viewpoint_is_a_translation_of_the_cloud() -> None:
    points, normals = CLOUDS["rope, PCA normals"]
    viewpoint = np.array([0.3, -0.2, 0.5])
    moved = vfh(points - viewpoint, normals)
    seen = vfh(points, normals, viewpoint=viewpoint)
    hit = 100.0 / (len(points) - 1)
    # float32 rounding of the shifted cloud may move a point or two across a bin edge
    assert np.abs(moved - seen).sum() <= 4 * hit + 1e-3


def test_vfh_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="vfh needs"):
        vfh(np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="vfh needs"):
        vfh(np.zeros((5, 3)), np.zeros((4, 3)))


def test_normals_face_the_camera() -> None:
    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(-0.1, 0.1, (2000, 2)), np.zeros(2000)])
    for camera, z in (((0.0, 0.0, 1.0), 1.0), ((0.0, 0.0, -1.0), -1.0)):
        normals = estimate_normals(plane, 0.02, camera)
        np.testing.assert_allclose(normals, np.tile([0.0, 0.0, z], (2000, 1)), atol=1e-9)
    sphere = _unit(rng.normal(size=(2000, 3)))
    normals = estimate_normals(sphere * 0.1, 0.03, (0.0, 0.0, 0.0))  # camera inside
    assert np.all(np.einsum("ij,ij->i", normals, -sphere) > 0.95)


def test_a_point_without_neighbours_faces_the_camera() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [1.0, 1.0, 0.0]])
    normals = estimate_normals(points, 0.01, (1.0, 1.0, 2.0))
    np.testing.assert_allclose(normals[2], [0.0, 0.0, 1.0])
    assert estimate_normals(np.zeros((0, 3)), 0.01, (0.0, 0.0, 1.0)).shape == (0, 3)
