"""The guarded policy: before it moves, the robot asks a model which of K candidate
trajectories of the primitive it chose will accomplish it, and runs the likeliest.

The scripted policy decides what to try (`knotlog.recorder.policy`); the guard only
changes how: it draws K variations of that primitive's plan from the same distribution
as the scripted robot, all of them before any runs, asks a `CandidateScorer` for each
one's probability of accomplishing the primitive, and runs the highest (the first on a
tie). With a threshold it gives up instead when no candidate reaches it (stop reason
"guard_gave_up").

Candidate 0 is drawn from the step's own stream (`policy.step_rng`), exactly as the
unguarded robot draws its one plan; candidate k >= 1 from a stream of its own,
`(seed, PLAN_STREAM, step, k)`. So K = 1 runs the unguarded episode, and the K = 4
candidates of a step are the first four of its K = 8 candidates.

The recorder knows no model: the scorer comes from a `ScorerFactory`, a picklable object
the program hands in (`knotlog.guard` makes one from a `knotlog train` file), opened in
the process that runs the episode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.exceptions import PlanningError
from knotlog.recorder.policy import (
    PLAN_STREAM,
    Action,
    Policy,
    ScriptedPolicy,
    Stop,
    draw_variation,
    step_rng,
)
from knotlog.recorder.primitives import Primitive, Scene
from knotlog.recorder.records import GuardChoice
from knotlog.recorder.settings import EpisodeSettings
from knotlog.recorder.trajectory import StepPlan


def candidate_rng(seed: int, step: int, candidate: int) -> np.random.Generator:
    """The random stream of one candidate: the step's own for candidate 0."""
    if candidate == 0:
        return step_rng(seed, step)
    sequence = np.random.SeedSequence(seed, spawn_key=(PLAN_STREAM, step, candidate))
    return np.random.default_rng(sequence)


@dataclass(frozen=True)
class Verdict:
    """The model's answer for one candidate."""

    predicted: str  # its label: "failure" or a primitive
    probability: float  # that the candidate accomplishes the attempted primitive


class CandidateScorer(Protocol):
    """What the guard asks of a model: one verdict per candidate plan of `primitive`,
    seen with the scene cloud the plans were made from."""

    def score(
        self,
        points_in_world: NDArray[np.float32],
        primitive: str,
        plans: Sequence[StepPlan],
    ) -> list[Verdict]: ...


class ScorerFactory(Protocol):
    """Opens the scorer in the process that runs the episode (picklable, for workers)."""

    def __call__(self) -> CandidateScorer: ...


@dataclass(frozen=True)
class GuardSpec:
    """The guard an episode runs with.

    Parameters
    ----------
    open_scorer
        Makes the scorer, in the process that runs the episode.
    candidates
        K, the candidates drawn per step (1: the unguarded robot's plan, scored).
    threshold
        Give up when no candidate's probability reaches it; None: never give up.
    model_sha256, model_kind
        The model file's SHA-256 and feature kind, for the episode's metadata.
    """

    open_scorer: ScorerFactory
    candidates: int
    threshold: float | None
    model_sha256: str
    model_kind: str

    def metadata(self) -> dict[str, object]:
        """The `guard` metadata of a guarded episode."""
        return {
            "candidates": self.candidates,
            "model_kind": self.model_kind,
            "model_sha256": self.model_sha256,
            "threshold": self.threshold,
        }


@dataclass(frozen=True)
class Candidate:
    index: int
    action: Action


class GuardedPolicy(ScriptedPolicy):
    """The scripted robot, which runs the likeliest of K candidate plans of each step."""

    def __init__(
        self, seed: int, settings: EpisodeSettings, guard: GuardSpec, scorer: CandidateScorer
    ) -> None:
        super().__init__(seed, settings)
        self.guard, self.scorer = guard, scorer

    def draw_candidates(self, step: int, primitive: Primitive, scene: Scene) -> list[Candidate]:
        """Every candidate of the step that can be planned, all drawn before any runs."""
        candidates = []
        for k in range(self.guard.candidates):
            rng = candidate_rng(self.seed, step, k)
            variation = draw_variation(rng, self.settings.noise)
            try:
                plan = primitive.plan(scene, self.memory, variation, rng)
            except PlanningError:
                continue
            candidates.append(Candidate(k, Action(step, primitive, variation, scene, plan)))
        return candidates

    def plan_step(self, step: int, primitive: Primitive, scene: Scene) -> Action | Stop:
        candidates = self.draw_candidates(step, primitive, scene)
        if not candidates:
            return Stop("cannot_plan")
        plans = [c.action.step_plan() for c in candidates]
        verdicts = self.scorer.score(scene.points_in_world, primitive.name, plans)
        if len(verdicts) != len(candidates):
            raise ValueError(f"the scorer gave {len(verdicts)} verdicts for {len(plans)} plans")
        best = max(range(len(candidates)), key=lambda i: (verdicts[i].probability, -i))
        verdict = verdicts[best]
        threshold = self.guard.threshold
        if threshold is not None and verdict.probability < threshold:
            return Stop("guard_gave_up")
        by_index = {c.index: v.probability for c, v in zip(candidates, verdicts, strict=True)}
        choice = GuardChoice(
            chosen=candidates[best].index,
            predicted=verdict.predicted,
            probability=verdict.probability,
            candidate_probabilities=tuple(
                by_index.get(k, math.nan) for k in range(self.guard.candidates)
            ),
        )
        return replace(candidates[best].action, guard=choice)


def make_policy(seed: int, settings: EpisodeSettings, guard: GuardSpec | None) -> Policy:
    """The policy an episode runs: scripted, or guarded when `guard` is given."""
    if guard is None:
        return ScriptedPolicy(seed, settings)
    return GuardedPolicy(seed, settings, guard, guard.open_scorer())
