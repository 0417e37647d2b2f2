"""Protobuf messages built from what an episode produces (pure functions, no I/O).

Standard data uses Foxglove's schemas, knotlog's own data the classes generated from
`schemas/knotlog/*.proto`. Every time is simulation time in integer nanoseconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.descriptor import Descriptor
from google.protobuf.timestamp_pb2 import Timestamp
from numpy.typing import NDArray

from knotlog.schemas import topics
from knotlog.schemas.generated.knotlog.gripper_state_pb2 import GripperState
from knotlog.schemas.generated.knotlog.step_plan_pb2 import StepPlan
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.message_classes import MESSAGE_CLASSES

if TYPE_CHECKING:
    from knotlog.recorder.camera import Camera
    from knotlog.recorder.executor import GripperSample
    from knotlog.recorder.primitives.base import Plan, Variation
    from knotlog.recorder.records import StepResult as StepOutcome


def descriptor(topic: topics.Topic) -> Descriptor:
    return cast(Descriptor, MESSAGE_CLASSES[topic.schema].DESCRIPTOR)


def timestamp(time_ns: int) -> Timestamp:
    seconds, nanos = divmod(time_ns, 1_000_000_000)
    return Timestamp(seconds=seconds, nanos=nanos)


_POINT_TYPES = {
    np.dtype(np.float32): PackedElementField.FLOAT32,
    np.dtype(np.float64): PackedElementField.FLOAT64,
}


def point_cloud(points: NDArray[np.floating], *, time_ns: int, frame_id: str) -> PointCloud:
    """(N, 3) points as x, y, z fields of their own float type (float32 or float64)."""
    array = np.ascontiguousarray(points)
    if array.ndim != 2 or array.shape[1] != 3 or array.dtype not in _POINT_TYPES:
        raise ValueError(f"expected (N, 3) float32/float64 points, got {array.dtype}{array.shape}")
    size = array.dtype.itemsize
    cloud = PointCloud(
        timestamp=timestamp(time_ns),
        frame_id=frame_id,
        point_stride=3 * size,
        data=array.tobytes(),
    )
    # An explicit identity pose: without a position submessage, rerun's MCAP converter
    # reads the cloud's instance pose as null and its .rrd fails `rerun rrd verify`.
    cloud.pose.position.SetInParent()
    cloud.pose.orientation.w = 1.0
    kind = _POINT_TYPES[array.dtype]
    for i, name in enumerate("xyz"):
        cloud.fields.add(name=name, offset=i * size, type=kind)
    return cloud


def frame_transform(
    child_frame_id: str,
    position: Sequence[float],
    orientation_xyzw: Sequence[float],
    *,
    time_ns: int,
    parent_frame_id: str = topics.WORLD_FRAME,
) -> FrameTransform:
    transform = FrameTransform(
        timestamp=timestamp(time_ns),
        parent_frame_id=parent_frame_id,
        child_frame_id=child_frame_id,
    )
    t, q = transform.translation, transform.rotation
    t.x, t.y, t.z = (float(v) for v in position)
    q.x, q.y, q.z, q.w = (float(v) for v in orientation_xyzw)
    return transform


def camera_transform(camera: Camera, *, time_ns: int) -> FrameTransform:
    return frame_transform(
        topics.CAMERA_FRAME, camera.position_in_world, camera.orientation_in_world, time_ns=time_ns
    )


def gripper_transforms(samples: Sequence[GripperSample]) -> FrameTransforms:
    """The grippers' tool frames at one instant (samples taken at the same time)."""
    return FrameTransforms(
        transforms=[
            frame_transform(
                topics.GRIPPER_FRAMES[s.gripper],
                s.pose.position,
                s.pose.orientation,
                time_ns=s.log_time_ns,
            )
            for s in samples
        ]
    )


def camera_calibration(camera: Camera, *, time_ns: int) -> CameraCalibration:
    """Pinhole intrinsics, no distortion (plumb_bob with zero coefficients), R = I."""
    intr = camera.intrinsics
    return CameraCalibration(
        timestamp=timestamp(time_ns),
        frame_id=topics.CAMERA_FRAME,
        width=intr.width,
        height=intr.height,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=[float(v) for v in intr.k_matrix().ravel()],
        R=[float(v) for v in np.eye(3).ravel()],
        P=[float(v) for v in intr.p_matrix().ravel()],
    )


def color_image(rgb: NDArray[np.uint8], *, time_ns: int) -> RawImage:
    height, width, _ = rgb.shape
    return RawImage(
        timestamp=timestamp(time_ns),
        frame_id=topics.CAMERA_FRAME,
        width=width,
        height=height,
        encoding="rgb8",
        step=3 * width,
        data=np.ascontiguousarray(rgb, dtype=np.uint8).tobytes(),
    )


def depth_image(depth_m: NDArray[np.float32], *, time_ns: int) -> RawImage:
    """Metric depth along the optical axis, little-endian float32; NaN where nothing hit."""
    height, width = depth_m.shape
    return RawImage(
        timestamp=timestamp(time_ns),
        frame_id=topics.CAMERA_FRAME,
        width=width,
        height=height,
        encoding="32FC1",
        step=4 * width,
        data=np.ascontiguousarray(depth_m, dtype="<f4").tobytes(),
    )


def gripper_state(sample: GripperSample) -> GripperState:
    return GripperState(
        timestamp=timestamp(sample.log_time_ns),
        gripper=sample.gripper,
        aperture_m=float(sample.aperture_m),
        closed=bool(sample.closed),
        held_links=[int(i) for i in sample.held_links],
    )


def step_result(result: StepOutcome) -> StepResult:
    message = StepResult(
        episode_seed=result.episode,
        index=result.step,
        attempted=result.attempted,
        label=result.label,
        reason=result.reason,
        crossings_before=result.crossings_before,
        crossings_after=result.crossings_after,
        overhand=result.overhand,
        start_time_ns=result.start_time_ns,
        end_time_ns=result.end_time_ns,
    )
    if result.guard is not None:
        g = message.guard
        g.chosen, g.predicted, g.probability = (
            result.guard.chosen,
            result.guard.predicted,
            result.guard.probability,
        )
        g.candidate_probabilities.extend(result.guard.candidate_probabilities)
    return message


def step_plan(
    plan: Plan,
    variation: Variation,
    *,
    episode_seed: int,
    index: int,
    primitive: str,
    time_ns: int,
) -> StepPlan:
    """The step's commanded plan (`knotlog.recorder.primitives.Plan`) and the variation drawn
    for it."""
    message = StepPlan(
        timestamp=timestamp(time_ns), episode_seed=episode_seed, index=index, primitive=primitive
    )
    v = message.variation
    v.grasp_offset_x_m, v.grasp_offset_y_m = variation.grasp_offset_m
    v.target_offset_x_m, v.target_offset_y_m = variation.target_offset_m
    v.height_scale, v.speed_scale, v.jitter_m = (
        variation.height_scale,
        variation.speed_scale,
        variation.jitter_m,
    )
    for trajectory in plan.trajectories:
        gripper = message.grippers.add(gripper=trajectory.gripper)
        for w in trajectory.waypoints:
            (x, y, z), (qx, qy, qz, qw) = w.pose.position, w.pose.orientation
            waypoint = gripper.waypoints.add(
                time_s=w.time_s, x=x, y=y, z=z, qx=qx, qy=qy, qz=qz, qw=qw, closed=w.closed
            )
            if w.opening_m is not None:
                waypoint.opening_m = w.opening_m
    if plan.goal_xy is not None:
        message.goal_in_world.x, message.goal_in_world.y = (float(c) for c in plan.goal_xy[:2])
    if plan.far_side_xy is not None:
        for x, y in np.asarray(plan.far_side_xy)[:, :2]:
            message.far_side_in_world.add(x=float(x), y=float(y))
    end = plan.working_end
    if end is not None:
        placed = message.working_end
        placed.gripper = end.gripper
        placed.x, placed.y, placed.z = end.point_in_world
        placed.heading_x, placed.heading_y = end.heading_xy
        placed.tip_ahead_m = end.tip_ahead_m
    return message
