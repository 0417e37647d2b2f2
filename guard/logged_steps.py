"""An episode file's steps as the guard saw them: each step's scene cloud, the plan that
ran (decoded back into the recorder's `StepPlan`), its result and the guard's choice.

With these the guard's verdict on a step that ran can be computed again, exactly: the
cloud is the float32 cloud the robot saw and the plan's waypoints are logged as doubles,
so a model scores a logged plan as it would have scored it before the step ran. This is
how `guard-study` gets K = 1 (the unguarded robot, scored) for every model from one
unguarded recording.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.geometry import Pose
from knotlog.recorder.trajectory import GripperTrajectory, StepPlan, Waypoint
from knotlog.schemas import topics
from knotlog.schemas.clouds import cloud_points
from knotlog.schemas.episode_file import EpisodeFile, episode_infos, step_results
from knotlog.schemas.generated.knotlog.step_plan_pb2 import StepPlan as StepPlanMessage
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult


@dataclass(frozen=True)
class LoggedStep:
    result: StepResult  # as logged, with its guard choice when there was one
    points_in_world: NDArray[np.float32]
    plan: StepPlan
    variation: dict[str, float]  # what the plan was drawn with (VARIATIONS: name -> value)


@dataclass(frozen=True)
class LoggedEpisode:
    path: Path
    seed: int
    end_reason: str
    knot_tied: bool
    metadata: dict[str, str]
    steps: list[LoggedStep]


# The variation's parts as the study compares them: offsets as lengths in the table plane.
VARIATIONS = ("grasp_offset_m", "target_offset_m", "height_scale", "speed_scale")


def variation(message: StepPlanMessage) -> dict[str, float]:
    v = message.variation
    return {
        "grasp_offset_m": float(np.hypot(v.grasp_offset_x_m, v.grasp_offset_y_m)),
        "target_offset_m": float(np.hypot(v.target_offset_x_m, v.target_offset_y_m)),
        "height_scale": v.height_scale,
        "speed_scale": v.speed_scale,
    }


def step_plan(message: StepPlanMessage) -> StepPlan:
    """The recorder's plan from its logged message."""
    trajectories = tuple(
        GripperTrajectory(
            g.gripper,
            tuple(
                Waypoint(
                    w.time_s,
                    Pose((w.x, w.y, w.z), (w.qx, w.qy, w.qz, w.qw)),
                    w.closed,
                    w.opening_m if w.HasField("opening_m") else None,
                )
                for w in g.waypoints
            ),
        )
        for g in message.grippers
    )
    return StepPlan(message.primitive, trajectories)


def read_episode(path: Path) -> LoggedEpisode:
    """The finished episode file at `path`, step by step."""
    with EpisodeFile.open(path, finished=True) as log:
        columns = log.columns([topics.STEP_RESULT, topics.STEP_PLAN, topics.SCENE_POINTS])
        results = step_results(columns)
        plans = [StepPlanMessage.FromString(p) for p in columns(topics.STEP_PLAN).payloads()]
        cloud_column = columns(topics.SCENE_POINTS)
        clouds = dict(zip(cloud_column.times.tolist(), cloud_column.payloads(), strict=True))
        (info,) = episode_infos(log.columns([topics.EPISODE_INFO]))
        metadata = dict(log.metadata)
    plan_of = {p.index: p for p in plans}
    steps = []
    for result in results:
        plan = plan_of[result.index]
        points = cloud_points(clouds[result.start_time_ns])
        steps.append(LoggedStep(result, points, step_plan(plan), variation(plan)))
    return LoggedEpisode(
        path, int(info.seed), info.end_reason, info.end_reason == "knot_tied", metadata, steps
    )
