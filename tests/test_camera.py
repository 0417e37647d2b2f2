"""Tests for recorder.camera: rendering a known pybullet scene and back-projecting it."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import numpy as np
import pybullet
import pytest
from scipy.spatial import cKDTree

from knotlog.recorder.camera import (
    Camera,
    CameraIntrinsics,
    RGBDFrame,
    Workspace,
    camera_to_world,
    depth_to_points_in_camera,
    render,
    scene_cloud,
)

BOX_CENTRE = (0.12, -0.07)  # off the optical axis, so a flipped axis would show
BOX_HALF = (0.03, 0.02, 0.025)  # top at z = 0.05
SPHERE = ((-0.15, 0.10), 0.02)  # resting on the table: top at z = 0.04


@pytest.fixture
def client() -> Iterator[int]:
    cid = pybullet.connect(pybullet.DIRECT)
    yield cid
    pybullet.disconnect(cid)


def add_table(cid: int) -> None:
    half = [1.0, 1.0, 0.01]
    shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    visual = pybullet.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.4, 0.35, 0.3, 1], physicsClientId=cid
    )
    pybullet.createMultiBody(0, shape, visual, basePosition=[0, 0, -0.01], physicsClientId=cid)


def add_box(cid: int, centre_xy: tuple[float, float], half: tuple[float, float, float]) -> None:
    visual = pybullet.createVisualShape(
        pybullet.GEOM_BOX, halfExtents=list(half), rgbaColor=[1, 0, 0, 1], physicsClientId=cid
    )
    pybullet.createMultiBody(0, -1, visual, basePosition=[*centre_xy, half[2]], physicsClientId=cid)


def add_sphere(cid: int, centre_xy: tuple[float, float], radius: float) -> None:
    visual = pybullet.createVisualShape(
        pybullet.GEOM_SPHERE, radius=radius, rgbaColor=[0, 0, 1, 1], physicsClientId=cid
    )
    pybullet.createMultiBody(0, -1, visual, basePosition=[*centre_xy, radius], physicsClientId=cid)


@pytest.fixture
def scene(client: int) -> int:
    add_table(client)
    add_box(client, BOX_CENTRE, BOX_HALF)
    add_sphere(client, *SPHERE)
    return client


def test_intrinsics_are_kinect_like() -> None:
    intr = CameraIntrinsics()
    assert (intr.width, intr.height) == (640, 480)
    assert math.degrees(2 * math.atan(intr.width / 2 / intr.fx)) == pytest.approx(58.0)
    assert intr.fx == intr.fy
    assert (intr.cx, intr.cy) == (319.5, 239.5)
    assert CameraIntrinsics.from_hfov(58.0) == intr
    assert intr.k_matrix().shape == (3, 3)
    p = intr.p_matrix()
    assert p.shape == (3, 4)
    np.testing.assert_array_equal(p[:, :3], intr.k_matrix())
    fields = intr.calibration_fields()
    assert fields["distortion_model"] == "plumb_bob"
    assert fields["K"] == intr.k_matrix().ravel().tolist()
    assert fields["P"] == p.ravel().tolist()
    assert fields["R"] == np.eye(3).ravel().tolist()
    assert fields["D"] == [0.0] * 5


def test_overhead_camera_looks_down_with_image_x_along_world_x() -> None:
    cam = Camera.overhead()
    pose = cam.world_from_camera()
    np.testing.assert_allclose(pose[:3, 3], [0, 0, 1])
    np.testing.assert_allclose(pose[:3, 0], [1, 0, 0], atol=1e-12)  # image x = world +x
    np.testing.assert_allclose(pose[:3, 2], [0, 0, -1], atol=1e-12)  # looking down
    # Same view as pybullet's look-at helper with "up" = +y.
    expected = pybullet.computeViewMatrix([0, 0, 1], [0, 0, 0], [0, 1, 0])
    np.testing.assert_allclose(cam.view_matrix(), expected, atol=1e-6)
    shifted = Camera.overhead(height_m=0.8, target_in_world=(0.1, 0.2, 0.0))
    assert shifted.position_in_world == (0.1, 0.2, 0.8)


def test_depth_at_image_centre_is_metric(client: int) -> None:
    add_table(client)
    frame = render(client, Camera.overhead())
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth_m.shape == (480, 640) and frame.depth_m.dtype == np.float32
    assert abs(frame.depth_m[240, 320] - 1.0) < 0.002
    add_box(client, (0.0, 0.0), (0.03, 0.03, 0.02))  # top at 4 cm
    frame = render(client, Camera.overhead(), log_time_ns=123)
    assert frame.log_time_ns == 123
    assert abs(frame.depth_m[240, 320] - (1.0 - 0.04)) < 0.002


def test_cloud_points_lie_on_the_objects_tops(scene: int) -> None:
    cam = Camera.overhead()
    cloud = scene_cloud(render(scene, cam), cam, voxel_size_m=0.0)
    assert cloud.dtype == np.float32 and cloud.shape[1] == 3
    # The box's top face, seen where its footprint is (away from the edges).
    (bx, by), (hx, hy, hz) = BOX_CENTRE, BOX_HALF
    inside = (np.abs(cloud[:, 0] - bx) < hx - 0.004) & (np.abs(cloud[:, 1] - by) < hy - 0.004)
    assert inside.sum() > 100
    np.testing.assert_allclose(cloud[inside, 2], 2 * hz, atol=0.003)
    top = cloud[cloud[:, 2] > 2 * hz - 0.003]
    np.testing.assert_allclose(top[:, :2].min(axis=0), [bx - hx, by - hy], atol=0.003)
    np.testing.assert_allclose(top[:, :2].max(axis=0), [bx + hx, by + hy], atol=0.003)
    # The sphere's highest point, above its centre.
    (sx, sy), r = SPHERE
    near = np.linalg.norm(cloud[:, :2] - [sx, sy], axis=1) < r
    peak = cloud[near][np.argmax(cloud[near, 2])]
    np.testing.assert_allclose(peak, [sx, sy, 2 * r], atol=0.003)


def test_projection_matches_intrinsics(scene: int) -> None:
    """The red box's pixels are where K puts the box's top face."""
    cam = Camera.overhead()
    rgb = render(scene, cam).rgb
    red = np.argwhere((rgb[:, :, 0] > 150) & (rgb[:, :, 1] < 60) & (rgb[:, :, 2] < 60))
    (bx, by), (_, _, hz) = BOX_CENTRE, BOX_HALF
    centre_cam = np.linalg.inv(cam.world_from_camera()) @ [bx, by, 2 * hz, 1.0]
    uvw = cam.intrinsics.k_matrix() @ centre_cam[:3]
    # Pixel centroid of the top face (the visible sides shift it by well under 2 px).
    assert abs(red[:, 1].mean() - uvw[0] / uvw[2]) < 2.0
    assert abs(red[:, 0].mean() - uvw[1] / uvw[2]) < 2.0


def test_table_is_removed_and_cloud_is_sorted(scene: int) -> None:
    cam = Camera.overhead()
    cloud = scene_cloud(render(scene, cam), cam)
    assert len(cloud) > 0
    assert cloud[:, 2].min() >= 0.002
    order = np.lexsort((cloud[:, 2], cloud[:, 1], cloud[:, 0]))
    np.testing.assert_array_equal(order, np.arange(len(cloud)))


def test_workspace_crops(scene: int) -> None:
    cam = Camera.overhead()
    frame = render(scene, cam)
    left_half = Workspace(x_max=0.0)
    cloud = scene_cloud(frame, cam, workspace=left_half)
    assert len(cloud) > 0 and cloud[:, 0].max() <= 0.0  # the sphere only
    assert cloud[:, 2].max() == pytest.approx(0.04, abs=0.003)
    low = scene_cloud(frame, cam, workspace=Workspace(z_max=0.03))
    assert low[:, 2].max() <= 0.03
    assert len(scene_cloud(frame, cam, workspace=Workspace(x_min=0.3))) == 0


def test_seeded_noise_is_reproducible(scene: int) -> None:
    cam = Camera.overhead()

    def cloud(seed: int) -> np.ndarray:
        frame = render(scene, cam, depth_noise_m=0.002, rng=np.random.default_rng(seed))
        return scene_cloud(frame, cam, table_clearance_m=0.01)

    np.testing.assert_array_equal(cloud(7), cloud(7))
    assert not np.array_equal(cloud(7), cloud(8))
    clean = [scene_cloud(render(scene, cam), cam) for _ in range(2)]
    np.testing.assert_array_equal(clean[0], clean[1])
    with pytest.raises(ValueError, match="rng"):
        render(scene, cam, depth_noise_m=0.002)


def test_noise_grows_with_range(client: int) -> None:
    add_table(client)
    cam = Camera.overhead(height_m=1.0)
    frame = render(client, cam, depth_noise_m=0.002, rng=np.random.default_rng(0))
    centre = frame.depth_m[200:280, 280:360]
    assert float(np.std(centre)) == pytest.approx(0.002, rel=0.1)
    far = render(
        client, Camera.overhead(height_m=2.0), depth_noise_m=0.002, rng=np.random.default_rng(0)
    )
    assert float(np.std(far.depth_m[200:280, 280:360])) == pytest.approx(0.008, rel=0.1)


def test_empty_scenes_give_empty_clouds(client: int) -> None:
    cam = Camera.overhead()
    nothing = render(client, cam)  # no bodies at all: no returns
    assert np.all(np.isnan(nothing.depth_m))
    assert scene_cloud(nothing, cam).shape == (0, 3)
    add_table(client)
    assert scene_cloud(render(client, cam), cam).shape == (0, 3)
    blank = RGBDFrame(np.zeros((480, 640, 3), np.uint8), np.full((480, 640), np.nan, np.float32))
    assert scene_cloud(blank, cam).dtype == np.float32


def test_back_projection_helpers_agree(scene: int) -> None:
    cam = Camera.overhead(target_in_world=(0.05, 0.0, 0.0))
    frame = render(scene, cam)
    points = camera_to_world(depth_to_points_in_camera(frame.depth_m, cam.intrinsics), cam)
    assert points.shape == (int(np.isfinite(frame.depth_m).sum()), 3)
    np.testing.assert_allclose(np.median(points[:, 2]), 0.0, atol=1e-4)  # mostly table
    cloud = scene_cloud(frame, cam, voxel_size_m=0.0)
    above = points[(points[:, 2] >= 0.002) & Workspace().contains(points)]
    assert len(cloud) == len(above)


def test_noise_aware_table_cut_leaves_no_carpet(scene: int) -> None:
    cam = Camera.overhead()
    frame = render(scene, cam, depth_noise_m=0.0015, rng=np.random.default_rng(0))
    cloud = scene_cloud(frame, cam)
    (bx, by), (sx, sy) = BOX_CENTRE, SPHERE[0]
    away = (np.hypot(cloud[:, 0] - bx, cloud[:, 1] - by) > 0.06) & (
        np.hypot(cloud[:, 0] - sx, cloud[:, 1] - sy) > 0.04
    )
    # 3 sigma lets ~0.1% of the table through: lone specks, not a surface.
    assert away.sum() < 1000
    spacing, _ = cKDTree(cloud[away, :2]).query(cloud[away, :2], k=2)
    assert np.median(spacing[:, 1]) > 0.01
    carpet = scene_cloud(frame, cam, noise_aware=False)
    assert len(carpet) > 10 * len(cloud)


def capsule_rope(cid: int, centre: np.ndarray, radius: float) -> None:
    """Visual capsules between successive centreline points (a rope that cannot move)."""
    for a, b in itertools.pairwise(centre):
        d = b - a
        length = float(np.linalg.norm(d))
        # Capsules lie along their local z: turn z onto the link's direction.
        axis = np.cross([0.0, 0.0, 1.0], d / length)
        angle = math.asin(min(float(np.linalg.norm(axis)), 1.0))
        angle = angle if d[2] / length >= 0 else math.pi - angle
        quat = pybullet.getQuaternionFromAxisAngle(
            (axis / np.linalg.norm(axis)).tolist(), angle, physicsClientId=cid
        )
        visual = pybullet.createVisualShape(
            pybullet.GEOM_CAPSULE,
            radius=radius,
            length=length,
            rgbaColor=[0.9, 0.75, 0.3, 1],
            physicsClientId=cid,
        )
        pybullet.createMultiBody(
            0,
            -1,
            visual,
            basePosition=((a + b) / 2).tolist(),
            baseOrientation=quat,
            physicsClientId=cid,
        )


def test_camera_to_rope_end_to_end(client: int) -> None:
    """A looped capsule rope, its over strand lifted one diameter at the crossing, is
    recovered from the rendered cloud alone, crossing heights included."""
    from knotlog.recorder.perception import estimate_rope

    r = 0.005
    t = np.linspace(-0.75 * np.pi, 0.75 * np.pi, 3000)
    xy = np.column_stack([0.6 * t - np.sin(t), -np.cos(t)])
    xy *= 0.8 / np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    t_cross = 1.6565  # 0.6 t = sin t: where the curve meets itself
    s_over = float(np.interp(-t_cross, t, s))
    lift = np.clip((0.035 - np.abs(s - s_over)) / 0.025, 0.0, 1.0)
    centre = np.column_stack([xy, r + 2 * r * lift])
    links = centre[np.searchsorted(s, np.arange(0.0, s[-1], 0.02))]
    add_table(client)
    capsule_rope(client, np.vstack([links, centre[-1:]]), r)
    cam = Camera.overhead()
    rope = estimate_rope(scene_cloud(render(client, cam), cam))
    assert rope.length_m == pytest.approx(s[-1], rel=0.05)
    dist = np.linalg.norm(rope.skeleton_in_world[:, None, :2] - centre[None, ::10, :2], axis=2).min(
        axis=1
    )
    assert dist.mean() < 0.005
    cross = centre[np.searchsorted(s, s_over), :2]
    over = rope.point_at(rope.fraction_of(np.append(cross, 0.03)))
    under = rope.point_at(rope.fraction_of(np.append(cross, 0.0)))
    assert over[2] > under[2] + 0.005
