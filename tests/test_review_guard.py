"""`knotlog review` of a guarded episode (`record --guard MODEL`): per step, what the guard
thought of the plan that ran (which candidate of K, its predicted label, its p(success) of
the attempted primitive) and whether the step then succeeded, read from the file alone;
with `--model` too, both, named apart. The model is made (`guard_support`), not trained:
only that the recording shows the file's verdicts matters, not that they are good."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import rerun as rr
from guard_support import save_model, synthetic_model
from knotlog_runner import knotlog
from test_review_episode import _scalars, read_rrd, verify

from knotlog.analysis.review import blueprint, episode, recording, texts
from knotlog.cli import main
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

GUARD_PLOT = "Guard: p(success) of the plan it chose"


@pytest.fixture(scope="module")
def guarded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(model file, one episode of at most two steps recorded with it at K = 2)."""
    base = tmp_path_factory.mktemp("review-guard")
    model = save_model(synthetic_model("traj"), base / "traj.knotlog-model")
    out = base / "logs"
    short = ("--episodes", "1", "--max-steps", "2", "--seed", "5", "--progress", "never")
    code = main(["record", "--out", str(out), "--guard", str(model), "--candidates", "2", *short])
    assert code == 0
    (path,) = out.glob("episode-*.mcap")
    return model, path


@pytest.fixture(scope="module")
def steps(guarded: tuple[Path, Path]) -> list[StepResult]:
    steps = episode.load(guarded[1]).steps
    assert steps and all(s.HasField("guard") for s in steps)
    return steps


@pytest.fixture(scope="module")
def saved(guarded: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The guarded episode reviewed without a model."""
    rrd = tmp_path_factory.mktemp("review-guard-rrd") / "guarded.rrd"
    assert main(["review", str(guarded[1]), "--save", str(rrd), "--progress", "never"]) == 0
    return rrd


def _outcome(step: StepResult) -> str:
    return "failed" if step.label == "failure" else "succeeded"


def test_the_guards_probability_of_each_step_is_plotted_at_its_start_by_outcome(
    saved: Path, steps: list[StepResult]
) -> None:
    verify(saved)
    plotted = {e: v for e, v in _scalars(saved).items() if e.startswith("/guard/")}
    expected: dict[str, list[tuple[int, float]]] = {}
    for s in steps:
        expected.setdefault(f"/guard/{_outcome(s)}", []).append(
            (s.start_time_ns, s.guard.probability)
        )
    assert plotted == expected  # the file's own verdicts, bit for bit
    assert not any(e.startswith("/confidence/") for e in read_rrd(saved).entities)  # no --model


def test_each_steps_text_and_card_say_which_candidate_ran_and_what_the_guard_thought(
    saved: Path, steps: list[StepResult]
) -> None:
    rrd = read_rrd(saved)
    lines = [text for _, text in rrd.texts["/log"]]
    cards = [text for _, text in rrd.texts["/step"]]
    assert len(lines) == len(cards) == len(steps)
    for s, text, card in zip(steps, lines, cards, strict=True):
        g = s.guard
        right = "right" if g.predicted == s.label else "wrong"
        assert text.endswith(
            f"; guard ran candidate {g.chosen} of 2, predicted {g.predicted}, "
            f"p(success) of the plan it chose {g.probability:.2f}: {right}, "
            f"the step {_outcome(s)}"
        )
        assert "confidence" not in text  # no model's prediction without --model
        assert f"| guard ran | candidate {g.chosen} of K = 2 " in card
        assert f"| guard predicted | `{g.predicted}` " in card
        assert f"| guard: p(success) of the plan it chose | {g.probability:.2f} " in card
        assert "| guard | `traj` model " in card and "K = 2, never gives up" in card


def test_with_a_model_both_are_shown_and_named_apart(
    guarded: tuple[Path, Path],
    steps: list[StepResult],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    model, path = guarded
    rrd_path = tmp_path / "both.rrd"
    run = knotlog(capsys, "review", str(path), "--model", str(model), "--save", str(rrd_path))
    assert run.code == 0, run.err
    assert "; predictions: " in run.out and "; guard's predictions: " in run.out
    rrd = read_rrd(rrd_path)
    assert any(e.startswith("/confidence/") for e in rrd.entities)
    assert any(e.startswith("/guard/") for e in rrd.entities)
    for (_, text), (_, card) in zip(rrd.texts["/log"], rrd.texts["/step"], strict=True):
        model_part, guard_part = text.split("; guard ran ")
        assert "(confidence " in model_part and "p(success)" not in model_part
        assert "p(success) of the plan it chose" in guard_part and "confidence" not in guard_part
        assert "| predicted | " in card and "| guard predicted | " in card


def test_a_failed_guarded_step_is_a_purple_cross_and_a_warning(
    guarded: tuple[Path, Path], steps: list[StepResult], tmp_path: Path
) -> None:
    ep = episode.load(guarded[1])
    failed = StepResult()
    failed.CopyFrom(ep.steps[0])
    failed.label = "failure"
    ep = dataclasses.replace(ep, steps=[failed, *ep.steps[1:]])
    rrd = tmp_path / "failed.rrd"
    rec = rr.RecordingStream("knotlog_review_test", recording_id="test-guard-failed")
    rec.save(rrd)
    recording.log_episode(rec, ep, key=ep.seed, predictions=None)
    rec.flush()
    rec.disconnect()
    assert _scalars(rrd)["/guard/failed"] == [(failed.start_time_ns, failed.guard.probability)]
    assert texts.line(ep.seed, failed, None).endswith("the step failed")
    assert texts.level(failed, None) == "WARN"


def test_only_a_guarded_recordings_blueprint_has_the_guards_plot() -> None:
    def views(bp: rr.blueprint.Blueprint) -> dict[str, str]:
        left = bp.root_container.contents[0]
        return {v.name: v.origin for v in left.contents}

    for playlist in (False, True):
        assert views(blueprint.default_blueprint(playlist=playlist, guarded=True))[GUARD_PLOT] == (
            "/guard"
        )
        assert GUARD_PLOT not in views(blueprint.default_blueprint(playlist=playlist))
    assert "- /guard/**" in blueprint.scene_view(guarded=True).contents
    assert "- /guard/**" not in blueprint.scene_view().contents


def test_an_unguarded_steps_texts_say_nothing_of_a_guard() -> None:
    step = StepResult(attempted="make_loop", label="make_loop", reason="ok")
    assert "guard" not in texts.line(1, step, None)
    assert "guard" not in texts.card(1, 1, step, None, guard_model="`traj` model x")
    assert texts.level(step, None) == "INFO"


def test_where_replays_guarded_steps_with_the_guards_plot(
    guarded: tuple[Path, Path],
    steps: list[StepResult],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / guarded[1].name).write_bytes(guarded[1].read_bytes())
    db = logs / "index.duckdb"
    assert main(["index", str(logs), "--db", str(db), "--progress", "never"]) == 0
    rrd = tmp_path / "where.rrd"
    run = knotlog(capsys, "review", "--db", str(db), "--where", "step >= 0", "--save", str(rrd))
    assert run.code == 0, run.err
    assert "; guard's predictions: " in run.out
    plotted = sorted(
        v for e, rows in _scalars(rrd).items() if e.startswith("/guard/") for v in rows
    )
    assert [p for _, p in plotted] == [s.guard.probability for s in steps]  # laid end to end
