"""What is known of an episode before it runs: its header, which becomes the file's
`episode` metadata record (every value a string, JSON for the structured ones)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from knotlog import __version__
from knotlog.schemas import SCHEMA_VERSION, topics

if TYPE_CHECKING:
    from knotlog.recorder.camera import Camera


def compact_json(value: object) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class EpisodeHeader:
    """What is known of an episode before it runs; it becomes the `episode` metadata."""

    seed: int
    base_seed: int
    index: int
    images: bool
    camera: Camera
    simulator: str  # e.g. "pybullet 3.2.7"
    platform: Mapping[str, object]  # recorder.log.platform_info.platform_info()
    episode_settings: Mapping[str, object]
    rope_params: Mapping[str, object]
    gripper_params: Mapping[str, object]
    physics_params: Mapping[str, object]
    # What `--guard` ran with (GuardSpec.metadata()); None: unguarded, and no `guard` key.
    guard: Mapping[str, object] | None = None
    software_version: str = __version__
    schema_version: int = SCHEMA_VERSION

    def camera_json(self) -> dict[str, str]:
        intr = self.camera.intrinsics
        intrinsics = {
            name: getattr(intr, name)
            for name in ("width", "height", "fx", "fy", "cx", "cy", "near_m", "far_m")
        }
        intrinsics["K"] = [float(v) for v in intr.k_matrix().ravel()]
        intrinsics["P"] = [float(v) for v in intr.p_matrix().ravel()]
        pose = {
            "parent_frame_id": topics.WORLD_FRAME,
            "child_frame_id": topics.CAMERA_FRAME,
            "position": list(self.camera.position_in_world),
            "orientation_xyzw": list(self.camera.orientation_in_world),
        }
        return {"camera_intrinsics": compact_json(intrinsics), "camera_pose": compact_json(pose)}

    def metadata(self) -> dict[str, str]:
        data = {
            "seed": str(self.seed),
            "base_seed": str(self.base_seed),
            "index": str(self.index),
            "software_version": self.software_version,
            "schema_version": str(self.schema_version),
            "simulator": self.simulator,
            "platform": compact_json(dict(self.platform)),
            "images": "true" if self.images else "false",
            "episode_settings": compact_json(dict(self.episode_settings)),
            "rope_params": compact_json(dict(self.rope_params)),
            "gripper_params": compact_json(dict(self.gripper_params)),
            "physics_params": compact_json(dict(self.physics_params)),
            **self.camera_json(),
        }
        assert tuple(data) == topics.METADATA_KEYS
        if self.guard is not None:
            data["guard"] = compact_json(dict(self.guard))
        return data
