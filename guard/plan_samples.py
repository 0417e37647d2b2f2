"""A candidate plan as the features see a step: the scene cloud the plan was made from,
and each gripper's tool poses at the times the executor would trace them.

The features of a recorded step are computed from the gripper samples the executor
logged while the plan ran (`knotlog.recorder.executor`: one sample every
`GRIPPER_SAMPLE_TICKS` physics ticks, of every gripper, from the step's first tick). A
candidate has not run, so its samples are the plan's commanded poses at those same ticks
(a gripper the plan does not move stays at its home pose, open). The commanded pose
leads the traced one by the drive's lag: docs/guard.md measures what that changes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.features.samples import StepSample, Trajectory
from knotlog.recorder.camera import Camera
from knotlog.recorder.executor import GRIPPER_SAMPLE_TICKS
from knotlog.recorder.trajectory import StepPlan
from knotlog.recorder.world import HOMES, PhysicsParams


def sample_ticks(duration_s: float, time_step_ns: int) -> NDArray[np.int64]:
    """The ticks at which the executor samples the grippers during a plan this long."""
    n_ticks = math.ceil(duration_s * 1e9 / time_step_ns)
    return np.arange(0, n_ticks + 1, GRIPPER_SAMPLE_TICKS, dtype=np.int64)


def plan_trajectories(
    plan: StepPlan, *, time_step_ns: int, homes: Mapping[str, object] = HOMES
) -> dict[str, Trajectory]:
    """Each gripper's commanded trajectory at the executor's sample ticks, times from 0."""
    ticks = sample_ticks(plan.duration_s, time_step_ns)
    times_s = np.asarray(ticks * (time_step_ns * 1e-9), np.float64)
    times_ns = ticks * time_step_ns
    by_name = {t.gripper: t for t in plan.trajectories}
    out: dict[str, Trajectory] = {}
    for name, home in HOMES.items():
        moving = by_name.get(name)
        if moving is not None:
            positions, quats, closed = moving.sample(times_s)
        else:
            n = len(ticks)
            positions = np.tile(np.asarray(home.position, np.float64), (n, 1))
            quats = np.tile(np.asarray(home.orientation, np.float64), (n, 1))
            closed = np.zeros(n, np.bool_)
        out[name] = Trajectory.from_arrays(times_ns, positions, quats, closed)
    return out


class PlanSampler:
    """Candidate plans as `StepSample`s, with the camera and physics every episode uses."""

    def __init__(self, camera: Camera | None = None, physics: PhysicsParams | None = None) -> None:
        camera = camera or Camera.overhead()
        self.camera_position = np.asarray(camera.position_in_world, np.float64)
        self.time_step_ns = (physics or PhysicsParams()).time_step_ns

    def sample(self, points_in_world: NDArray[np.float32], plan: StepPlan) -> StepSample:
        points = np.asarray(points_in_world, np.float32).reshape(-1, 3)
        trajectories = plan_trajectories(plan, time_step_ns=self.time_step_ns)
        return StepSample(points, self.camera_position, trajectories)
