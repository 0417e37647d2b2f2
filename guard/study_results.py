"""What each run of `guard-study` came to: knots per episode with their interval and
against K = 1 over the same episodes, steps per knot, failures per attempted primitive,
give-ups, wall time per step, and how the guard's probabilities held up (reliability,
and the spread of the candidates it chose among).

K = 1 for a model is the unguarded run scored by that model (`logged_steps`: exactly the
verdicts a K = 1 guard gives), so one unguarded recording serves every model.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from knotlog.guard.logged_steps import VARIATIONS, LoggedEpisode, read_episode
from knotlog.guard.scorer import ModelScorer
from knotlog.guard.study_runs import StudyRun, Timing
from knotlog.guard.study_stats import (
    Interval,
    Reliability,
    paired_difference,
    paired_ratio,
    reliability,
    wilson,
)
from knotlog.recorder.log import dataset
from knotlog.recorder.primitives import SEQUENCE


@dataclass(frozen=True)
class StepVerdicts:
    """Per step of a run (in episode, then step order): the probability of the candidate
    that ran, whether it succeeded, and every candidate's probability."""

    probability: np.ndarray
    success: np.ndarray
    first: np.ndarray  # candidate 0's probability: what the unguarded plan would have got
    spread: np.ndarray  # max - min over the candidates that could be planned
    chosen_other: np.ndarray  # a candidate other than 0 ran


@dataclass
class Row:
    """One model at one K."""

    kind: str
    candidates: int
    run: str  # the folder its episodes are in
    episodes: int
    knots: int
    steps: int
    knots_per_episode: Interval
    against_k1: Interval | None = None  # knots / knots at K = 1, paired
    difference_k1: Interval | None = None  # knots per episode minus K = 1's, paired
    steps_per_knot: float = math.nan
    give_ups: int = 0
    failures: dict[str, dict[str, float]] = field(default_factory=dict)
    picked: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    s_per_step: float | None = None
    timing_note: str = ""
    reliability: Reliability | None = None
    mean_probability: float = math.nan
    mean_first_probability: float = math.nan
    mean_spread: float = math.nan
    chosen_other: float = math.nan
    knot_vector: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def as_dict(self) -> dict[str, object]:
        def interval(i: Interval | None) -> object:
            return i.as_dict() if i is not None else None

        return {
            "kind": self.kind,
            "candidates": self.candidates,
            "run": self.run,
            "episodes": self.episodes,
            "knots": self.knots,
            "steps": self.steps,
            "knots_per_episode": interval(self.knots_per_episode),
            "knots_against_k1": interval(self.against_k1),
            "knots_per_episode_minus_k1": interval(self.difference_k1),
            "steps_per_knot": self.steps_per_knot,
            "give_ups": self.give_ups,
            "failures_per_attempted_primitive": self.failures,
            "variation_of_the_plans_run": self.picked,
            "wall_s_per_step": self.s_per_step,
            "wall_time": self.timing_note,
            "reliability": self.reliability.as_dict() if self.reliability else None,
            "mean_probability_of_the_plan_that_ran": self.mean_probability,
            "mean_probability_of_candidate_0": self.mean_first_probability,
            "mean_candidate_spread": self.mean_spread,
            "share_of_steps_another_candidate_ran": self.chosen_other,
        }


def load_run(out: Path, run: StudyRun, episodes: int) -> list[LoggedEpisode]:
    files = dataset.episode_files(out / run.name)
    return [read_episode(files[seed]) for seed in sorted(files)[:episodes]]


def knot_tied(episode: LoggedEpisode) -> bool:
    """As the index's `knot_tied`: the episode's last step leaves the overhand."""
    return bool(episode.steps) and bool(episode.steps[-1].result.overhand)


def logged_verdicts(episodes: Sequence[LoggedEpisode]) -> StepVerdicts:
    """The guard's choices as the guarded run logged them."""
    p, y, first, spread, other = [], [], [], [], []
    for episode in episodes:
        for step in episode.steps:
            g = step.result.guard
            candidates = np.asarray(g.candidate_probabilities, np.float64)
            planned = candidates[np.isfinite(candidates)]
            p.append(g.probability)
            y.append(step.result.label == step.result.attempted)
            first.append(candidates[0] if len(candidates) else math.nan)
            spread.append(float(planned.max() - planned.min()) if len(planned) else 0.0)
            other.append(g.chosen != 0)
    return StepVerdicts(*(np.asarray(a) for a in (p, y, first, spread, other)))


def scored_verdicts(
    episodes: Sequence[LoggedEpisode], scorer: ModelScorer
) -> tuple[StepVerdicts, float]:
    """The unguarded steps scored by a model, as a K = 1 guard scores them; and the
    seconds per step the scoring took (the guard's cost at K = 1)."""
    p, y = [], []
    start = time.perf_counter()
    for episode in episodes:
        for step in episode.steps:
            (verdict,) = scorer.score(step.points_in_world, step.result.attempted, [step.plan])
            p.append(verdict.probability)
            y.append(step.result.label == step.result.attempted)
    seconds = (time.perf_counter() - start) / max(len(p), 1)
    probability = np.asarray(p, np.float64)
    zeros = np.zeros(len(p))
    verdicts = StepVerdicts(probability, np.asarray(y), probability, zeros, zeros.astype(bool))
    return verdicts, seconds


def picked(
    episodes: Sequence[LoggedEpisode], unguarded: Sequence[LoggedEpisode]
) -> dict[str, dict[str, dict[str, float]]]:
    """Per primitive and part of the variation: its mean in the plans this run ran and in
    the unguarded robot's, and, among the unguarded steps, the success rate of those above
    its median less that of those below (what the part does to the primitive): where the
    guard moves a part against that sign, the model cannot tell what it does."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for primitive in (p.name for p in SEQUENCE):
        ran = [s for e in episodes for s in e.steps if s.result.attempted == primitive]
        base = [s for e in unguarded for s in e.steps if s.result.attempted == primitive]
        if not ran or len(base) < 2:
            continue
        ok = np.asarray([s.result.label == primitive for s in base], np.float64)
        parts = {}
        for name in VARIATIONS:
            values = np.asarray([s.variation[name] for s in base])
            above = values > np.median(values)
            effect = (
                ok[above].mean() - ok[~above].mean() if above.any() and (~above).any() else math.nan
            )
            parts[name] = {
                "mean_ran": float(np.mean([s.variation[name] for s in ran])),
                "mean_unguarded": float(values.mean()),
                "success_above_median_less_below": float(effect),
            }
        out[primitive] = parts
    return out


def failures(episodes: Sequence[LoggedEpisode]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for primitive in (p.name for p in SEQUENCE):
        tried = [s for e in episodes for s in e.steps if s.result.attempted == primitive]
        failed = sum(s.result.label != primitive for s in tried)
        rate = failed / len(tried) if tried else math.nan
        out[primitive] = {"attempts": len(tried), "failures": failed, "failure_rate": rate}
    return out


def row(
    kind: str,
    candidates: int,
    run: StudyRun,
    episodes: Sequence[LoggedEpisode],
    verdicts: StepVerdicts,
    *,
    timing: Timing,
) -> Row:
    knots = np.asarray([knot_tied(e) for e in episodes], np.float64)
    steps = sum(len(e.steps) for e in episodes)
    n_knots = int(knots.sum())
    return Row(
        kind=kind,
        candidates=candidates,
        run=run.name,
        episodes=len(episodes),
        knots=n_knots,
        steps=steps,
        knots_per_episode=wilson(n_knots, len(episodes)),
        steps_per_knot=steps / n_knots if n_knots else math.inf,
        give_ups=sum(e.end_reason == "guard_gave_up" for e in episodes),
        failures=failures(episodes),
        s_per_step=timing.s_per_step,
        reliability=reliability(verdicts.probability, verdicts.success),
        mean_probability=float(np.mean(verdicts.probability)),
        mean_first_probability=float(np.nanmean(verdicts.first)),
        mean_spread=float(np.mean(verdicts.spread)),
        chosen_other=float(np.mean(verdicts.chosen_other)),
        knot_vector=knots,
    )


def compare_to_k1(rows: list[Row]) -> None:
    """Each row's knots against its model's K = 1 row, over the same episodes."""
    base = {r.kind: r for r in rows if r.candidates == 1}
    for r in rows:
        k1 = base.get(r.kind)
        if k1 is None or r is k1 or len(k1.knot_vector) != len(r.knot_vector):
            continue
        r.against_k1 = paired_ratio(r.knot_vector, k1.knot_vector)
        r.difference_k1 = paired_difference(r.knot_vector, k1.knot_vector)
