"""What an episode produces, one dataclass per record: each step's outcome, and everything
a log needs to replay the step (the settings it ran with: `knotlog.recorder.settings`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.executor import GripperSample, RopeSample
from knotlog.recorder.primitives.base import Plan, Variation


@dataclass(frozen=True)
class GuardChoice:
    """What the guarded policy chose for a step, before it ran (`knotlog.recorder.guard`)."""

    chosen: int  # the candidate that ran: 0 is the one an unguarded robot runs
    predicted: str  # the model's label for it
    probability: float  # the model's probability that it accomplishes the attempted primitive
    candidate_probabilities: tuple[float, ...]  # per candidate drawn; NaN: could not be planned

    def as_dict(self) -> dict[str, object]:
        return {
            "guard_chosen": self.chosen,
            "guard_predicted": self.predicted,
            "guard_probability": self.probability,
        }


@dataclass(frozen=True)
class StepResult:
    episode: int  # the episode's seed
    step: int
    attempted: str
    label: str  # the attempted primitive when its post-condition held, else "failure"
    reason: str  # "ok", or why the step failed ("missed_grasp", "slipped", ...)
    crossings_before: str
    crossings_after: str
    overhand: bool
    start_time_ns: int
    end_time_ns: int
    guard: GuardChoice | None = None  # None: the robot ran unguarded

    def as_dict(self) -> dict[str, object]:
        """The outcome's fields (the guard's too, when the robot ran guarded)."""
        guard = self.guard.as_dict() if self.guard is not None else {}
        return {
            "episode": self.episode,
            "step": self.step,
            "attempted": self.attempted,
            "label": self.label,
            "reason": self.reason,
            "crossings_before": self.crossings_before,
            "crossings_after": self.crossings_after,
            "overhand": self.overhand,
            **guard,
        }


@dataclass(frozen=True)
class StepRecord:
    """One step: the scene before it, the trajectories during it, and its result."""

    result: StepResult
    scene_points_in_world: NDArray[np.float32]
    gripper_samples: tuple[GripperSample, ...]
    rope_samples: tuple[RopeSample, ...]
    rgb: NDArray[np.uint8] | None = None
    depth_m: NDArray[np.float32] | None = None
    # What the policy commanded (None in records made without a policy, as in tests).
    plan: Plan | None = None
    variation: Variation | None = None
