"""Every message class a knotlog log uses, by its full name (which is also its MCAP
schema name): knotlog's own messages and the Foxglove ones."""

from __future__ import annotations

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import Message

from knotlog.schemas import topics
from knotlog.schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo
from knotlog.schemas.generated.knotlog.gripper_state_pb2 import GripperState
from knotlog.schemas.generated.knotlog.step_plan_pb2 import StepPlan
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

MESSAGE_CLASSES: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        EpisodeInfo,
        StepResult,
        StepPlan,
        GripperState,
        PointCloud,
        CameraCalibration,
        FrameTransform,
        FrameTransforms,
        RawImage,
    )
}
assert {t.schema for t in topics.TOPICS} <= set(MESSAGE_CLASSES)
