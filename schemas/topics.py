"""Every name a knotlog log uses: topics, schemas, encodings, frames, metadata keys.

The one place these strings are spelled; the writer, the reader, `knotlog info`, the
tests and docs/log-format.md's topic table (checked by a test) all follow `TOPICS`.
"""

from __future__ import annotations

from dataclasses import dataclass

SCHEMA_ENCODING = "protobuf"  # schema data: a serialized google.protobuf.FileDescriptorSet
MESSAGE_ENCODING = "protobuf"
COMPRESSION = "zstd"
PROFILE = ""  # no well-known MCAP profile applies
FILE_PREFIX, FILE_SUFFIX, PARTIAL_SUFFIX = "episode-", ".mcap", ".partial"

# Frames (foxglove frame ids).
WORLD_FRAME = "world"
CAMERA_FRAME = "camera"  # optical: x right, y down, z forward
GRIPPER_FRAMES = {"left": "gripper_left", "right": "gripper_right"}  # tool frames

# The `episode` metadata record: every value a string, JSON for the structured ones.
METADATA_NAME = "episode"
METADATA_KEYS = (
    "seed",
    "base_seed",
    "index",
    "software_version",
    "schema_version",
    "simulator",
    "platform",  # Python, CPU, numpy/scipy/open3d/pybullet, SIMD and BLAS, as JSON
    "images",
    "episode_settings",  # EpisodeSettings as JSON
    "rope_params",  # RopeParams as JSON
    "gripper_params",  # GripperParams as JSON
    "physics_params",  # PhysicsParams as JSON
    "camera_intrinsics",  # CameraIntrinsics as JSON, with K (3x3) and P (3x4) row-major
    "camera_pose",  # world -> camera: position and xyzw orientation, as JSON
)
# Keys a file holds only when they apply: `guard` (the guard the robot ran with, as JSON:
# the model's SHA-256 and feature kind, the candidates K and the threshold) only in files
# recorded with `--guard`, so an unguarded file is what it was before the key existed.
OPTIONAL_METADATA_KEYS = ("guard",)
# Keys that differ from episode to episode of one recording; `--resume` compares the rest,
# `platform` too: a recording completed on another platform would not be reproducible.
PER_EPISODE_KEYS = frozenset({"seed", "index"})


@dataclass(frozen=True)
class Topic:
    name: str
    schema: str  # the protobuf message's full name, also the MCAP schema name
    rate: str  # in simulation time
    frame: str  # frame of the data, or "-"
    images_only: bool = False


EPISODE_INFO = Topic("/episode", "knotlog.EpisodeInfo", "once, at the episode's end", "-")
STEP_RESULT = Topic("/step/result", "knotlog.StepResult", "once per step, at its end", "-")
STEP_PLAN = Topic("/step/plan", "knotlog.StepPlan", "once per step, at its start", WORLD_FRAME)
SCENE_POINTS = Topic(
    "/camera/points", "foxglove.PointCloud", "once per step, at its start", WORLD_FRAME
)
CAMERA_CALIBRATION = Topic(
    "/camera/calibration", "foxglove.CameraCalibration", "once per step, at its start", CAMERA_FRAME
)
CAMERA_TRANSFORM = Topic(
    "/tf/camera", "foxglove.FrameTransform", "once per step, at its start", "world -> camera"
)
GRIPPER_TRANSFORMS = Topic(
    "/tf/grippers",
    "foxglove.FrameTransforms",
    "60 Hz while the step's plan runs",
    "world -> gripper_left, gripper_right",
)
GRIPPER_STATES = {
    name: Topic(
        f"/gripper/{name}/state", "knotlog.GripperState", "60 Hz while the step's plan runs", "-"
    )
    for name in GRIPPER_FRAMES
}
ROPE_LINKS = Topic(
    "/rope/links", "foxglove.PointCloud", "20 Hz while the step's plan runs", WORLD_FRAME
)
CAMERA_COLOR = Topic(
    "/camera/color", "foxglove.RawImage", "once per step, at its start", CAMERA_FRAME, True
)
CAMERA_DEPTH = Topic(
    "/camera/depth", "foxglove.RawImage", "once per step, at its start", CAMERA_FRAME, True
)

TOPICS: tuple[Topic, ...] = (
    EPISODE_INFO,
    STEP_RESULT,
    STEP_PLAN,
    SCENE_POINTS,
    CAMERA_CALIBRATION,
    CAMERA_TRANSFORM,
    GRIPPER_TRANSFORMS,
    *GRIPPER_STATES.values(),
    ROPE_LINKS,
    CAMERA_COLOR,
    CAMERA_DEPTH,
)


def topics(*, images: bool) -> tuple[Topic, ...]:
    """The topics of a log recorded with or without `--images`, in channel-id order."""
    return tuple(t for t in TOPICS if images or not t.images_only)


def episode_file_name(seed: int) -> str:
    return f"{FILE_PREFIX}{seed}{FILE_SUFFIX}"


def seed_of_file_name(name: str) -> int | None:
    """The seed in `episode-<seed>.mcap`, or None for any other name."""
    if not (name.startswith(FILE_PREFIX) and name.endswith(FILE_SUFFIX)):
        return None
    digits = name[len(FILE_PREFIX) : -len(FILE_SUFFIX)]
    return int(digits) if digits.isdigit() and str(int(digits)) == digits else None
