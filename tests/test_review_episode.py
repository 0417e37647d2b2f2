"""`knotlog review EPISODE`: the .rrd it writes read back with rerun's own reader (entities,
both timelines, the step texts), damaged and non-MCAP files, predictions marked right or
wrong (serving the web viewer: test_review_serve.py)."""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from knotlog_runner import knotlog, run_knotlog
from mcap.reader import NonSeekingReader, make_reader
from rerun.chunk import RrdReader

from knotlog.analysis.review import blueprint, episode, grippers, palette, recording
from knotlog.analysis.review.texts import Prediction
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

RERUN = Path(sys.executable).with_name("rerun")
EPISODE_ENTITIES = {
    "/log",
    "/step",
    "/world/camera",
    "/world/scene",
    "/world/rope/links",
    "/world/rope/centreline",
    *(f"/world/grippers/{g}" for g in ("left", "right")),
    *(f"/world/grippers/{g}/jaws" for g in ("left", "right")),
    *(f"/world/trajectories/{g}" for g in ("left", "right")),
}


@dataclass
class Rrd:
    """What a saved recording holds, read with `rerun.chunk.RrdReader` only."""

    recording_id: str
    entities: set[str] = field(default_factory=set)
    timelines: dict[str, set[str]] = field(default_factory=lambda: defaultdict(set))
    rows: dict[str, int] = field(default_factory=lambda: defaultdict(int))  # temporal
    chunks: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    times: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))  # sim_time
    steps: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))  # step
    texts: dict[str, list[tuple[int, str]]] = field(default_factory=lambda: defaultdict(list))


def read_rrd(path: Path) -> Rrd:
    reader = RrdReader(path)
    (store,) = reader.recordings()
    out = Rrd(store.recording_id)
    for chunk in reader.stream(store=store).to_chunks():
        entity = chunk.entity_path
        out.entities.add(entity)
        out.timelines[entity] |= set(chunk.timeline_names)
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "sim_time" in names:  # temporal rows (static ones have no time)
            out.chunks[entity] += 1
            out.rows[entity] += chunk.num_rows
            out.times[entity] += batch.column("sim_time").cast(pa.int64()).to_pylist()
            out.steps[entity] += batch.column("step").to_pylist()
        for name in ("TextLog:text", "TextDocument:text"):
            if name in names:
                times = batch.column("sim_time").cast(pa.int64()).to_pylist()
                for t, texts in zip(times, batch.column(name).to_pylist(), strict=True):
                    out.texts[entity] += [(t, text) for text in texts]
    for texts in out.texts.values():
        texts.sort()
    return out


def plain_steps(path: Path) -> list[StepResult]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return [StepResult.FromString(m.data) for _, _, m in reader.iter_messages(["/step/result"])]


def plain_times(path: Path, topic: str) -> list[int]:
    with open(path, "rb") as f:
        return [m.log_time for _, _, m in make_reader(f).iter_messages([topic])]


def verify(rrd: Path) -> None:
    done = subprocess.run(
        [str(RERUN), "rrd", "verify", str(rrd)], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr


@pytest.fixture(scope="module")
def episode_file(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the session recording's first episode with the most steps."""
    files = sorted(recorded_one_worker.glob("episode-*.mcap"))
    chosen = max(files, key=lambda p: len(plain_steps(p)))
    target = tmp_path_factory.mktemp("review") / chosen.name
    shutil.copyfile(chosen, target)
    return target


@pytest.fixture(scope="module")
def saved(episode_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    rrd = tmp_path_factory.mktemp("saved") / "episode.rrd"
    done = run_knotlog("review", str(episode_file), "--save", str(rrd))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"wrote {rrd}") and not done.stderr
    return rrd


def test_the_saved_recording_verifies_and_holds_every_entity(saved: Path) -> None:
    verify(saved)
    entities = read_rrd(saved).entities - {"/__properties"}
    plots = {e for e in entities if e.startswith(("/verdicts/", "/confidence/"))}
    assert entities - plots == EPISODE_ENTITIES
    assert "/verdicts/label/success" in plots or "/verdicts/label/failure" in plots


def _scalars(path: Path) -> dict[str, list[tuple[int, float]]]:
    """(sim_time, value) of every Scalars row, by entity."""
    reader = RrdReader(path)
    (store,) = reader.recordings()
    out: dict[str, list[tuple[int, float]]] = defaultdict(list)
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            times = batch.column("sim_time").cast(pa.int64()).to_pylist()
            for t, values in zip(times, batch.column("Scalars:scalars").to_pylist(), strict=True):
                out[chunk.entity_path] += [(t, v) for v in values]
    return out


def test_the_strip_has_each_steps_attempted_primitive_and_label_at_its_start(
    saved: Path, episode_file: Path
) -> None:
    points = _scalars(saved)
    for step in plain_steps(episode_file):
        label = "failure" if step.label == "failure" else "success"
        at = step.start_time_ns
        assert (at, 2.0) in points[f"/verdicts/attempted/{step.attempted}"]
        assert (at, 1.0) in points[f"/verdicts/label/{label}"]
    assert not any(e.startswith(("/verdicts/prediction", "/confidence")) for e in points)


def test_the_scene_cloud_is_coloured_by_height_above_the_table(saved: Path) -> None:
    reader = RrdReader(saved)
    (store,) = reader.recordings()
    heights, colours = [], []
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/world/scene" and "Points3D:positions" in batch.schema.names:
            for row in batch.column("Points3D:positions").to_pylist():
                heights += [p[2] for p in row]
            for row in batch.column("Points3D:colors").to_pylist():
                colours += row
    assert heights and len(colours) == len(heights)
    low, high = colours[heights.index(min(heights))], colours[heights.index(max(heights))]
    assert low != high  # packed RGBA: the lowest point darker blue, the highest paler
    assert palette.height_colours(np.array([[0, 0, 0.0], [0, 0, 1.0]])).tolist() == [
        list(palette.HEIGHT_RGB[0]),
        list(palette.HEIGHT_RGB[-1]),
    ]


def test_the_default_blueprint_looks_at_the_table_from_a_set_eye_45_degrees_up() -> None:
    eye, target = np.array(blueprint.EYE_POSITION_M), np.array(blueprint.EYE_TARGET_M)
    assert abs(target[2]) < 1e-9  # on the table top
    down = eye - target
    assert np.degrees(np.arctan2(down[2], np.hypot(down[0], down[1]))) == pytest.approx(45, abs=2)
    controls = blueprint.scene_view().properties["EyeControls3D"]
    for field_, expected in (("position", eye), ("look_target", target)):
        (logged,) = getattr(controls, field_).as_arrow_array().to_pylist()
        assert np.allclose(logged, expected, atol=1e-6)


def test_rope_and_gripper_rows_are_on_both_timelines_at_the_log_times(
    saved: Path, episode_file: Path
) -> None:
    rrd = read_rrd(saved)
    steps = plain_steps(episode_file)
    for entity, topic in (
        ("/world/rope/links", "/rope/links"),
        ("/world/grippers/left", "/tf/grippers"),
    ):
        assert rrd.timelines[entity] == {"sim_time", "step"}
        logged = plain_times(episode_file, topic)
        assert sorted(rrd.times[entity]) == sorted(logged)
        for t, k in zip(rrd.times[entity], rrd.steps[entity], strict=True):
            assert steps[k].start_time_ns <= t <= steps[k].end_time_ns
        # batched: a few chunks of many rows, not a row per log call
        assert rrd.rows[entity] == len(logged) and rrd.chunks[entity] <= 3


def test_each_step_has_a_text_with_attempted_label_reason_and_crossings(
    saved: Path, episode_file: Path
) -> None:
    rrd = read_rrd(saved)
    steps = plain_steps(episode_file)
    texts = [text for _, text in rrd.texts["/log"]]
    assert len(texts) == len(steps)
    for step, text in zip(steps, texts, strict=True):
        assert f"step {step.index}: attempted {step.attempted}, label {step.label}" in text
        assert f"reason {step.reason}" in text and "crossings" in text
    assert [t for t, _ in rrd.texts["/log"]] == [s.start_time_ns for s in steps]
    assert rrd.steps["/log"] == [s.index for s in steps]
    assert len(rrd.texts["/step"]) == len(steps)


def test_each_step_has_its_scene_cloud_and_a_trajectory_strip_per_gripper(
    saved: Path, episode_file: Path
) -> None:
    rrd = read_rrd(saved)
    steps = plain_steps(episode_file)
    starts = sorted(plain_times(episode_file, "/camera/points"))
    assert sorted(rrd.times["/world/scene"]) == starts
    for gripper in ("left", "right"):
        assert rrd.steps[f"/world/trajectories/{gripper}"] == [s.index for s in steps]
        assert rrd.rows[f"/world/grippers/{gripper}/jaws"] == len(
            plain_times(episode_file, f"/gripper/{gripper}/state")
        )


def test_a_second_review_gives_the_same_recording_id_and_entities(
    saved: Path, episode_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    again = tmp_path / "again.rrd"
    assert knotlog(capsys, "review", str(episode_file), "--save", str(again)).code == 0
    first, second = read_rrd(saved), read_rrd(again)
    assert first.recording_id == second.recording_id
    assert first.entities == second.entities and first.rows == second.rows


def test_without_a_display_it_saves_next_to_the_episode(
    episode_file: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    copy = tmp_path / episode_file.name
    shutil.copyfile(episode_file, copy)
    run = knotlog(capsys, "review", str(copy))
    assert run.code == 0, run.err
    assert (tmp_path / episode_file.name.replace(".mcap", ".rrd")).is_file()
    spawn = knotlog(capsys, "review", str(copy), "--spawn")
    assert spawn.code == 2 and spawn.err.count("\n") == 1 and "display" in spawn.err


def test_a_truncated_episode_shows_its_complete_steps_with_a_one_line_warning(
    episode_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = episode_file.read_bytes()
    cut = tmp_path / episode_file.name
    cut.write_bytes(data[: len(data) * 3 // 4])
    complete = []
    with open(cut, "rb") as f:
        try:
            for _, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == "/step/result":
                    complete.append(StepResult.FromString(message.data))
        except Exception:
            pass  # the torn tail
    assert 1 <= len(complete) < len(plain_steps(episode_file))
    rrd_path = tmp_path / "cut.rrd"
    run = knotlog(capsys, "review", str(cut), "--save", str(rrd_path))
    assert run.code == 0
    (line,) = run.err.splitlines()
    noun = "step" if len(complete) == 1 else "steps"
    assert line.startswith(
        f"knotlog: warning: {cut.name}: truncated after step {complete[-1].index}"
    )
    assert f"showing {len(complete)} complete {noun}" in line
    verify(rrd_path)
    rrd = read_rrd(rrd_path)
    assert len(rrd.texts["/log"]) == len(complete)
    assert max(rrd.times["/world/rope/links"]) <= complete[-1].end_time_ns


@pytest.mark.parametrize("content", [None, b"", b"not an mcap file\n", b"\x89MCAP0\r\n\x01"])
def test_a_missing_or_unreadable_file_is_one_line_and_exit_1(
    content: bytes | None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "episode-9.mcap"
    if content is not None:
        path.write_bytes(content)
    run = knotlog(capsys, "review", str(path), "--save", str(tmp_path / "x.rrd"))
    assert run.code == 1 and run.out == ""
    assert run.err.startswith(f"knotlog: {path}: ") and run.err.count("\n") == 1


def test_model_predictions_come_from_analysis_model_predict(
    episode_file: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The contract with analysis.model: predict(model_file, episode_file) gives (step,
    label, confidence) triples. A stand-in for it (this test's only) predicts every step as
    its true label but the last."""
    steps = plain_steps(episode_file)
    calls = []

    def predict(model_file: Path, episode_path: Path) -> list[tuple[int, str, float]]:
        calls.append((model_file, episode_path))
        out = [(s.index, s.label, 0.75) for s in steps]
        out[-1] = (steps[-1].index, "no such label", 0.25)
        return out

    monkeypatch.setattr(importlib.import_module("knotlog.analysis.model"), "predict", predict)
    model, rrd_path = tmp_path / "m.model", tmp_path / "m.rrd"
    run = knotlog(
        capsys, "review", str(episode_file), "--model", str(model), "--save", str(rrd_path)
    )
    assert run.code == 0, run.err
    assert calls == [(model, episode_file)]
    assert f"predictions: {len(steps) - 1} right, 1 wrong" in run.out
    texts = [text for _, text in read_rrd(rrd_path).texts["/log"]]
    assert all(t.endswith("(confidence 0.75): right") for t in texts[:-1])
    assert texts[-1].endswith("predicted no such label (confidence 0.25): wrong")


def test_predictions_are_shown_and_marked_right_or_wrong(
    episode_file: Path, tmp_path: Path
) -> None:
    ep = episode.load(episode_file)
    first, second = ep.steps[0], ep.steps[1]
    other = "failure" if second.label != "failure" else "straighten"
    predictions = {
        (ep.seed, first.index): Prediction(first.label, 0.91),
        (ep.seed, second.index): Prediction(other, 0.42),
    }
    rec = rr.RecordingStream("knotlog_review_test", recording_id="test-predictions")
    rrd = tmp_path / "predicted.rrd"
    rec.save(rrd)
    recording.log_episode(rec, ep, key=ep.seed, predictions=predictions)
    rec.flush()
    rec.disconnect()
    texts = [text for _, text in read_rrd(rrd).texts["/log"]]
    assert texts[0].endswith(f"predicted {first.label} (confidence 0.91): right")
    assert texts[1].endswith(f"predicted {other} (confidence 0.42): wrong")
    cards = [text for _, text in read_rrd(rrd).texts["/step"]]
    assert "✓ right" in cards[0] and "✗ wrong" in cards[1]


def test_the_gripper_sketch_matches_the_simulated_gripper() -> None:
    from knotlog.recorder import gripper

    assert grippers.FINGER_HALF == gripper.FINGER_HALF
    assert grippers.PALM_HALF == gripper.PALM_HALF
    assert (grippers.FINGER_CENTRE_Z, grippers.PALM_CENTRE_Z) == (
        gripper.FINGER_CENTRE_Z,
        gripper.PALM_CENTRE_Z,
    )


def test_an_episode_whose_name_is_not_utf8_is_reviewed_and_named_escaped(
    episode_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    odd = tmp_path / os.fsdecode(b"episode-\xff.mcap")
    shutil.copyfile(episode_file, odd)
    rrd = tmp_path / os.fsdecode(b"review-\xfe.rrd")
    run = knotlog(capsys, "review", str(odd), "--save", str(rrd))
    assert run.code == 0 and run.err == "", run.err
    assert run.out.startswith(f"wrote {tmp_path}/review-\\xfe.rrd (")
    readable = Path(shutil.copyfile(rrd, tmp_path / "review.rrd"))  # rerun takes UTF-8 only
    verify(readable)
    assert read_rrd(readable).entities >= EPISODE_ENTITIES
