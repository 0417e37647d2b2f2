"""Simulated overhead RGB-D camera (Kinect-like) and the scene point cloud built from it.

Frames: the camera frame is the optical one (x right, y down, z forward into the scene);
the world frame has z up and the table top at z = 0. Pybullet wants OpenGL conventions
(camera looks along -z, y up), so the view/projection matrices are built here from the
optical pose and pinhole intrinsics instead of pybullet's look-at/FOV helpers; that keeps
rendering and back-projection consistent by construction.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import open3d as o3d
import pybullet
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

_KINECT_HFOV_DEG = 58.0


def _focal_from_hfov(width: int, hfov_deg: float) -> float:
    return (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics; pixel centres sit at integer coordinates (ROS convention)."""

    width: int = 640
    height: int = 480
    fx: float = _focal_from_hfov(640, _KINECT_HFOV_DEG)
    fy: float = _focal_from_hfov(640, _KINECT_HFOV_DEG)
    cx: float = (640 - 1) / 2.0
    cy: float = (480 - 1) / 2.0
    near_m: float = 0.1
    far_m: float = 3.0

    @classmethod
    def from_hfov(
        cls,
        hfov_deg: float = _KINECT_HFOV_DEG,
        width: int = 640,
        height: int = 480,
        near_m: float = 0.1,
        far_m: float = 3.0,
    ) -> CameraIntrinsics:
        f = _focal_from_hfov(width, hfov_deg)  # square pixels: fx == fy
        c = ((width - 1) / 2.0, (height - 1) / 2.0)
        return cls(width, height, f, f, c[0], c[1], near_m, far_m)

    def k_matrix(self) -> NDArray[np.float64]:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def p_matrix(self) -> NDArray[np.float64]:
        """3x4 projection for foxglove.CameraCalibration (R = identity, D = zeros, plumb_bob)."""
        return np.hstack([self.k_matrix(), np.zeros((3, 1))])

    def calibration_fields(self) -> dict[str, object]:
        """The fields of a foxglove.CameraCalibration (row-major lists; no distortion)."""
        return {
            "width": self.width,
            "height": self.height,
            "distortion_model": "plumb_bob",
            "D": [0.0] * 5,
            "K": self.k_matrix().ravel().tolist(),
            "R": np.eye(3).ravel().tolist(),
            "P": self.p_matrix().ravel().tolist(),
        }

    def opengl_projection(self) -> list[float]:
        """Column-major 4x4 OpenGL projection reproducing K (image row 0 at the top)."""
        w, h, n, f = self.width, self.height, self.near_m, self.far_m
        proj = np.zeros((4, 4))
        proj[0, 0] = 2.0 * self.fx / w
        proj[0, 2] = 1.0 - 2.0 * (self.cx + 0.5) / w
        proj[1, 1] = 2.0 * self.fy / h
        proj[1, 2] = 2.0 * (self.cy + 0.5) / h - 1.0
        proj[2, 2] = -(f + n) / (f - n)
        proj[2, 3] = -2.0 * f * n / (f - n)
        proj[3, 2] = -1.0
        return [float(v) for v in proj.T.ravel()]


# Optical axes -> OpenGL camera axes (flip y and z).
_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Camera:
    intrinsics: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    position_in_world: tuple[float, float, float] = (0.0, 0.0, 1.0)
    orientation_in_world: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # x,y,z,w

    def __post_init__(self) -> None:
        # Plain float tuples whatever was passed (lists, numpy arrays): hashable, exact.
        pos = tuple(float(v) for v in self.position_in_world)
        quat = tuple(float(v) for v in self.orientation_in_world)
        if len(pos) != 3 or len(quat) != 4:
            raise ValueError("position is (x, y, z), orientation a quaternion (x, y, z, w)")
        object.__setattr__(self, "position_in_world", pos)
        object.__setattr__(self, "orientation_in_world", quat)

    @classmethod
    def overhead(
        cls,
        height_m: float = 1.0,
        target_in_world: tuple[float, float, float] = (0.0, 0.0, 0.0),
        intrinsics: CameraIntrinsics | None = None,
    ) -> Camera:
        """Look straight down; image x = world +x, image y = world -y (180 deg about x)."""
        tx, ty, tz = target_in_world
        return cls(
            intrinsics=intrinsics or CameraIntrinsics(),
            position_in_world=(float(tx), float(ty), float(tz) + height_m),
            orientation_in_world=(1.0, 0.0, 0.0, 0.0),
        )

    def world_from_camera(self) -> NDArray[np.float64]:
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_quat(self.orientation_in_world).as_matrix()
        pose[:3, 3] = self.position_in_world
        return pose

    def view_matrix(self) -> list[float]:
        """Column-major world->OpenGL-eye matrix for pybullet.getCameraImage."""
        world_from_gl = self.world_from_camera()
        world_from_gl[:3, :3] = world_from_gl[:3, :3] @ _OPTICAL_TO_GL
        return [float(v) for v in np.linalg.inv(world_from_gl).T.ravel()]

    def projection_matrix(self) -> list[float]:
        return self.intrinsics.opengl_projection()


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    rgb: NDArray[np.uint8]  # (H, W, 3)
    depth_m: NDArray[np.float32]  # (H, W) along the optical axis; NaN = no return
    log_time_ns: int = 0


def render(
    client_id: int,
    camera: Camera,
    *,
    depth_noise_m: float = 0.0,
    rng: np.random.Generator | None = None,
    log_time_ns: int = 0,
) -> RGBDFrame:
    """Render with the CPU TinyRenderer (works in DIRECT mode, deterministic)."""
    intr = camera.intrinsics
    _, _, rgba, zbuf, _ = pybullet.getCameraImage(
        intr.width,
        intr.height,
        viewMatrix=camera.view_matrix(),
        projectionMatrix=camera.projection_matrix(),
        renderer=pybullet.ER_TINY_RENDERER,
        flags=pybullet.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client_id,
    )
    rgb = np.ascontiguousarray(
        np.asarray(rgba, dtype=np.uint8).reshape(intr.height, intr.width, 4)[:, :, :3]
    )
    zb = np.asarray(zbuf, dtype=np.float64).reshape(intr.height, intr.width)
    n, f = intr.near_m, intr.far_m
    # Invert the OpenGL depth mapping: zbuf in [0,1] -> eye-space distance along the axis.
    depth = f * n / (f - (f - n) * zb)
    depth[zb >= 1.0 - 1e-5] = np.nan  # nothing hit: the cleared buffer (~1, not quite)
    if depth_noise_m > 0.0:
        if rng is None:
            raise ValueError("depth_noise_m > 0 needs an rng (for reproducible noise)")
        # Kinect-like: the depth error grows with the square of the range.
        depth = depth + rng.standard_normal(depth.shape) * (depth_noise_m * depth**2)
    return RGBDFrame(rgb=rgb, depth_m=depth.astype(np.float32), log_time_ns=log_time_ns)


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box in world that the scene cloud is cropped to."""

    x_min: float = -0.5
    x_max: float = 0.5
    y_min: float = -0.4
    y_max: float = 0.4
    z_min: float = -0.02
    z_max: float = 0.3

    def contains(self, points_in_world: NDArray[np.floating]) -> NDArray[np.bool_]:
        p = points_in_world
        return (
            (p[:, 0] >= self.x_min)
            & (p[:, 0] <= self.x_max)
            & (p[:, 1] >= self.y_min)
            & (p[:, 1] <= self.y_max)
            & (p[:, 2] >= self.z_min)
            & (p[:, 2] <= self.z_max)
        )


@functools.lru_cache(maxsize=8)
def _pixel_rays(intr: CameraIntrinsics) -> NDArray[np.float32]:
    """(H*W, 3) rays with z = 1 in the camera frame; cached since intrinsics rarely change."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    rays = np.stack(
        [(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones(u.shape)], axis=-1
    ).reshape(-1, 3)
    return rays.astype(np.float32)


@functools.lru_cache(maxsize=4)
def _world_rays(camera: Camera) -> NDArray[np.float32]:
    """Pixel rays rotated into world (a point is then ray * depth + camera position)."""
    rotation = camera.world_from_camera()[:3, :3].astype(np.float32)
    # einsum, not `@`: float32 (N, 3) @ (3, 3) goes through a slow BLAS path (~0.1 s).
    rays: NDArray[np.float32] = np.einsum("nj,ij->ni", _pixel_rays(camera.intrinsics), rotation)
    return rays


def _valid_depth(depth_m: NDArray[np.float32], intr: CameraIntrinsics) -> NDArray[np.bool_]:
    z = depth_m.reshape(-1)
    return (z > intr.near_m) & (z < intr.far_m)  # NaN compares False, so it drops out


def depth_to_points_in_camera(
    depth_m: NDArray[np.float32], intrinsics: CameraIntrinsics
) -> NDArray[np.float32]:
    """Back-project every valid pixel to (N, 3) points in the optical camera frame."""
    z = depth_m.reshape(-1)
    valid = _valid_depth(depth_m, intrinsics)
    return _pixel_rays(intrinsics)[valid] * z[valid, None]


def camera_to_world(points_in_camera: NDArray[np.floating], camera: Camera) -> NDArray[np.float64]:
    pose = camera.world_from_camera()
    points = np.asarray(points_in_camera, dtype=np.float64)
    world: NDArray[np.float64] = np.einsum("nj,ij->ni", points, pose[:3, :3]) + pose[:3, 3]
    return world


def depth_to_points_in_world(depth_m: NDArray[np.float32], camera: Camera) -> NDArray[np.float32]:
    """Back-project every valid pixel straight into world (N, 3)."""
    z = depth_m.reshape(-1)
    valid = _valid_depth(depth_m, camera.intrinsics)
    origin = np.asarray(camera.position_in_world, dtype=np.float32)
    return _world_rays(camera)[valid] * z[valid, None] + origin


def scene_cloud(
    frame: RGBDFrame,
    camera: Camera,
    *,
    workspace: Workspace = Workspace(),  # frozen, so sharing one default is safe
    voxel_size_m: float = 0.004,
    table_height_m: float = 0.0,
    table_clearance_m: float = 0.002,
    noise_aware: bool = True,
) -> NDArray[np.float32]:
    """Workspace points above the (known) table, voxel-downsampled, sorted by (x, y, z).

    The table is cut at `table_height_m + table_clearance_m`. With `noise_aware`, the
    clearance is raised to 3x the depth noise the table itself shows in this frame, so
    noise leaves only sparse specks, not a carpet (with no noise nothing changes)."""
    z = frame.depth_m.reshape(-1)
    rays = _world_rays(camera)
    origin = np.asarray(camera.position_in_world, dtype=np.float32)
    # Cut on world height first: it is one multiply-add per pixel and drops the table,
    # which is most of the image, before the full 3D points are formed.
    height = rays[:, 2] * z + origin[2]
    valid = _valid_depth(frame.depth_m, camera.intrinsics)
    clearance = np.float32(table_clearance_m)
    if noise_aware:  # the noise grows with range squared, so the cut does too
        spread_at_1m = _table_spread(height[valid], z[valid], table_height_m)
        clearance = np.maximum(clearance, 3.0 * spread_at_1m * z**2)
    keep = valid & (height >= table_height_m + clearance) & (height >= workspace.z_min)
    keep &= height <= workspace.z_max
    idx = np.flatnonzero(keep)
    points = (rays[idx] * z[idx, None] + origin).astype(np.float64)
    points = points[workspace.contains(points)]
    if len(points) == 0:
        return np.zeros((0, 3), dtype=np.float32)
    if voxel_size_m > 0.0:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        points = np.asarray(cloud.voxel_down_sample(voxel_size_m).points)
    # open3d's voxel order is an implementation detail; sorting makes the output canonical.
    order = np.lexsort((points[:, 2], points[:, 1], points[:, 0]))
    return np.ascontiguousarray(points[order], dtype=np.float32)


def _table_spread(
    height: NDArray[np.float32], depth: NDArray[np.float32], table_height_m: float
) -> float:
    """Robust std, scaled to 1 m range, of the heights seen near the table (most pixels
    are the table): what depth noise does to a flat surface."""
    height, depth = height[::7], depth[::7]  # a sample is plenty and keeps this cheap
    near = np.abs(height - table_height_m) < 0.02
    if np.count_nonzero(near) < 100:
        return 0.0
    scaled = (height[near] - table_height_m) / depth[near] ** 2
    return float(1.4826 * np.median(np.abs(scaled - np.median(scaled))))
