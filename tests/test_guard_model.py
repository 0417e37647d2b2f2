"""`--guard MODEL` with model files: what the guard refuses (in one line, before any
episode runs), what a guarded recording says of its model, and that the guard's verdict
on a plan that ran can be had again from the log (which is how `guard-study` scores the
unguarded robot). The models are made by `guard_support`, not trained."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from guard_support import LABELS, save_model, synthetic_model
from knotlog_runner import knotlog

from knotlog.guard.logged_steps import read_episode
from knotlog.guard.scorer import ModelScorer
from knotlog.recorder.log import dataset
from knotlog.schemas import topics
from knotlog.schemas.episode_file import EpisodeFile, episode_infos
from knotlog.schemas.generated.knotlog import step_result_pb2

SHORT = ("--episodes", "1", "--max-steps", "2", "--seed", "5", "--progress", "never")


@pytest.fixture(scope="module")
def guarded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(model file, folder of one episode recorded with it at K = 3 by a worker process)."""
    base = tmp_path_factory.mktemp("guarded")
    model = save_model(synthetic_model("traj"), base / "traj.knotlog-model")
    out = base / "logs"
    from knotlog.cli import main

    code = main(["record", "--out", str(out), "--guard", str(model), "--candidates", "3",
                 "--workers", "2", *SHORT])  # fmt: skip
    assert code == 0
    return model, out


def one_line_error(run_err: str) -> bool:
    return run_err.count("\n") == 1 and "Traceback" not in run_err


def test_a_model_of_other_features_than_the_guard_computes_is_refused_in_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    odd = save_model(synthetic_model("traj", n_features=61), tmp_path / "odd.knotlog-model")
    run = knotlog(capsys, "simulate", "--guard", str(odd), *SHORT)
    assert run.code == 1 and one_line_error(run.err)
    assert run.err.startswith(f"knotlog: {odd}: ")
    assert "the traj transformer gives 62 values per step, the model takes 61" in run.err
    assert run.out == ""  # refused before the first episode, not in it


def test_a_model_without_a_primitives_class_is_refused_in_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    classes = tuple(c for c in LABELS if c != "tighten")
    path = save_model(synthetic_model(classes=classes), tmp_path / "no-tighten.knotlog-model")
    run = knotlog(capsys, "record", "--out", str(tmp_path / "logs"), "--guard", str(path), *SHORT)
    assert run.code == 1 and one_line_error(run.err)
    assert "has no class 'tighten'" in run.err
    assert not (tmp_path / "logs").exists() or not any((tmp_path / "logs").iterdir())


def test_a_file_that_is_no_model_and_guard_options_without_a_guard_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    junk = tmp_path / "junk.knotlog-model"
    junk.write_bytes(b"not a zip")
    run = knotlog(capsys, "simulate", "--guard", str(junk), *SHORT)
    assert run.code == 1 and one_line_error(run.err) and str(junk) in run.err
    for option in (("--candidates", "4"), ("--threshold", "0.5")):
        run = knotlog(capsys, "simulate", *option, *SHORT)
        assert run.code == 1 and one_line_error(run.err)
        assert run.err == f"knotlog: {option[0]} needs --guard MODEL\n"
    run = knotlog(capsys, "simulate", "--guard", str(junk), "--candidates", "0", *SHORT)
    assert run.code == 2 and "--candidates: expected an integer in [1, 64], got '0'" in run.err


def test_a_guarded_recording_names_its_model_and_k_and_each_step_its_choice(
    guarded: tuple[Path, Path],
) -> None:
    model, out = guarded
    (path,) = dataset.episode_files(out).values()
    with EpisodeFile.open(path, finished=True) as log:
        guard = json.loads(log.metadata["guard"])
        (info,) = episode_infos(log.columns([topics.EPISODE_INFO]))
    assert guard == {
        "candidates": 3,
        "model_kind": "traj",
        "model_sha256": hashlib.sha256(model.read_bytes()).hexdigest(),
        "threshold": None,
    }
    assert json.loads(info.guard_json) == guard
    episode = read_episode(path)
    assert episode.steps
    for step in episode.steps:
        g = step.result.guard
        assert len(g.candidate_probabilities) == 3
        assert g.probability == max(p for p in g.candidate_probabilities if np.isfinite(p))
        assert g.probability == g.candidate_probabilities[g.chosen]


def test_the_guards_verdict_on_the_plan_that_ran_is_had_again_from_the_log(
    guarded: tuple[Path, Path],
) -> None:
    from knotlog.analysis.model.modelfile import load

    model, out = guarded
    scorer = ModelScorer(load(model))
    (path,) = dataset.episode_files(out).values()
    for step in read_episode(path).steps:
        (verdict,) = scorer.score(step.points_in_world, step.result.attempted, [step.plan])
        assert verdict.probability == step.result.guard.probability  # bit for bit
        assert verdict.predicted == step.result.guard.predicted


def test_resuming_with_another_guard_is_refused_in_one_line(
    capsys: pytest.CaptureFixture[str], guarded: tuple[Path, Path]
) -> None:
    model, out = guarded
    run = knotlog(capsys, "record", "--out", str(out), "--guard", str(model),
                  "--candidates", "4", "--resume", *SHORT)  # fmt: skip
    assert run.code == 1 and one_line_error(run.err)
    assert "guard.candidates 3, now 4" in run.err
    run = knotlog(capsys, "record", "--out", str(out), "--resume", *SHORT)
    assert run.code == 1 and "guard recorded, now none" in run.err


def version_1_step_result() -> type:
    """StepResult as a reader from before the guard field knows it: the same message
    without field 11, from its own descriptor pool."""
    file = descriptor_pb2.FileDescriptorProto()
    step_result_pb2.DESCRIPTOR.CopyToProto(file)
    file.name = "version_1/step_result.proto"
    file.package = "version_1"
    (message,) = [m for m in file.message_type if m.name == "StepResult"]
    kept = [f for f in message.field if f.number != 11]
    del message.field[:]
    message.field.extend(kept)
    del file.message_type[:]
    file.message_type.add().CopyFrom(message)
    del file.dependency[:]
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("version_1.StepResult"))


def test_a_version_1_reader_reads_a_guarded_step_result_as_it_was(
    guarded: tuple[Path, Path],
) -> None:
    _, out = guarded
    (path,) = dataset.episode_files(out).values()
    old = version_1_step_result()
    with EpisodeFile.open(path, finished=True) as log:
        payloads = log.columns([topics.STEP_RESULT])(topics.STEP_RESULT).payloads()
    for payload in payloads:
        new = step_result_pb2.StepResult.FromString(payload)
        assert new.HasField("guard")
        seen = old.FromString(payload)
        assert (seen.attempted, seen.label, seen.index) == (new.attempted, new.label, new.index)
        new.ClearField("guard")
        seen.DiscardUnknownFields()  # what it kept of the guard, unread, it would write back
        assert seen.SerializeToString() == new.SerializeToString()
