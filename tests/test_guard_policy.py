"""The guarded policy (`knotlog.recorder.guard`) with scorers made for the test: K = 1
is the unguarded robot, every candidate is drawn before any runs, the K candidates of a
step nest, and a threshold gives up. No model is read: the scorers are plain objects."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from knotlog.recorder import environment
from knotlog.recorder.episode import run_episode
from knotlog.recorder.guard import CandidateScorer, GuardSpec, Verdict
from knotlog.recorder.log.recording import RecordConfig, record_episode
from knotlog.recorder.records import StepRecord
from knotlog.recorder.settings import EpisodeSettings
from knotlog.recorder.trajectory import StepPlan
from knotlog.schemas import topics
from knotlog.schemas.episode_file import EpisodeFile, step_results

SETTINGS = EpisodeSettings(max_steps=3)


@dataclass
class Recorder:
    """A scorer that remembers every call, and what happened in between."""

    events: list[tuple[str, object]] = field(default_factory=list)
    probability: float | None = None  # None: candidate k gets 0.1 + 0.1 k

    def score(
        self, points_in_world: NDArray[np.float32], primitive: str, plans: Sequence[StepPlan]
    ) -> list[Verdict]:
        self.events.append(("score", tuple(plans)))
        return [
            Verdict(primitive, self.probability if self.probability is not None else 0.1 + 0.1 * k)
            for k in range(len(plans))
        ]


@dataclass(frozen=True)
class Opens:
    scorer: Recorder

    def __call__(self) -> CandidateScorer:
        return self.scorer


def guard(scorer: Recorder, candidates: int, threshold: float | None = None) -> GuardSpec:
    return GuardSpec(Opens(scorer), candidates, threshold, "0" * 64, "test")


def steps(
    seed: int, spec: GuardSpec | None, settings: EpisodeSettings = SETTINGS
) -> list[StepRecord]:
    return list(run_episode(seed, settings, guard=spec))


def topic_payloads(path: Path) -> dict[str, list[bytes]]:
    with EpisodeFile.open(path, finished=True) as log:
        names = [c.topic for c in log.channels]
        columns = log.columns(names)
        return {name: list(columns(name).payloads()) for name in names}


def test_with_one_candidate_the_guarded_robot_records_the_unguarded_episode_byte_for_byte(
    tmp_path: Path,
) -> None:
    plain = RecordConfig(tmp_path / "plain", 0, SETTINGS, fsync=False)
    scored = replace(plain, out=tmp_path / "k1", guard=guard(Recorder(), 1))
    for config in (plain, scored):
        config.out.mkdir()
        record_episode(config, 0)
    (a,), (b,) = (sorted(c.out.glob("*.mcap")) for c in (plain, scored))
    left, right = topic_payloads(a), topic_payloads(b)
    assert left.keys() == right.keys()
    for topic in left:
        if topic in (topics.STEP_RESULT.name, topics.EPISODE_INFO.name):
            continue
        assert left[topic] == right[topic], topic  # clouds, poses, rope, plans
    with EpisodeFile.open(b, finished=True) as log:
        results = step_results(log.columns([topics.STEP_RESULT]))
        assert all(r.HasField("guard") and r.guard.chosen == 0 for r in results)
        assert "guard" in log.metadata
    with EpisodeFile.open(a, finished=True) as log:
        unguarded = step_results(log.columns([topics.STEP_RESULT]))
        assert "guard" not in log.metadata
    for r in results:
        r.ClearField("guard")
    assert [r.SerializeToString() for r in results] == [r.SerializeToString() for r in unguarded]


def test_every_candidate_is_drawn_and_scored_before_any_of_them_runs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    scorer = Recorder()
    executed = environment.Environment.execute

    def execute(self: environment.Environment, plan: StepPlan) -> object:
        scorer.events.append(("execute", plan))
        return executed(self, plan)

    monkeypatch.setattr(environment.Environment, "execute", execute)
    records = steps(0, guard(scorer, 4))
    assert records
    kinds = [kind for kind, _ in scorer.events]
    # One scoring of all candidates, then the one run, step after step.
    assert kinds == ["score", "execute"] * len(records)
    for (_, scored), (_, ran), record in zip(
        scorer.events[::2], scorer.events[1::2], records, strict=True
    ):
        assert isinstance(scored, tuple) and len(scored) == 4
        assert record.result.guard is not None
        # The highest probability (the last candidate here) is the plan that ran.
        assert record.result.guard.chosen == 3
        assert ran == scored[3]


def test_the_candidates_of_fewer_are_the_first_of_more() -> None:
    two, eight = Recorder(), Recorder()
    one_step = replace(SETTINGS, max_steps=1)
    steps(1, guard(two, 2), one_step)
    steps(1, guard(eight, 8), one_step)
    (_, few), (_, many) = two.events[0], eight.events[0]
    assert isinstance(few, tuple) and isinstance(many, tuple)
    assert few == many[:2]
    assert len(set(map(repr, many))) == 8  # noise > 0: eight different candidates


def test_below_the_threshold_the_robot_gives_up_before_it_moves() -> None:
    scorer = Recorder(probability=0.2)
    run = run_episode(0, SETTINGS, guard=guard(scorer, 2, threshold=0.5))
    assert list(run) == []
    assert run.stop_reason == "guard_gave_up"
    assert [kind for kind, _ in scorer.events] == ["score"]
