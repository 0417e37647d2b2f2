"""What the progress bars and spinners on stderr show (`--progress always`, stderr
captured): the time elapsed and left, `record`'s count of steps or episodes with the
steps shown either way, a spinner where a command prepares before its bar, and one
while `train`, `predict` and `review` work."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from knotlog_runner import knotlog
from learn_support import synthetic_index
from rich.progress import Progress

from knotlog.core.progress import CountProgress, Status, TimeColumn
from knotlog.recorder.progress import StepProgress, StepTally
from knotlog.recorder.records import StepResult

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def shown(err: str) -> list[str]:
    """Every state the bars drew on stderr, escape codes removed, in order."""
    return [line.strip() for line in ANSI.sub("", err).replace("\r", "\n").splitlines()]


def result(episode: int, step: int) -> StepResult:
    return StepResult(episode, step, "make_loop", "make_loop", "ok", "", "", False, 0, 1)


def test_the_time_column_shows_the_time_elapsed_and_the_time_left_at_the_recent_rate() -> None:
    now = [0.0]
    progress = Progress(get_time=lambda: now[0])
    task = progress.add_task("", total=10)
    assert str(TimeColumn().render(progress.tasks[0])) == "· 0:00 elapsed · ? left"
    for t in (2.0, 4.0):
        now[0] = t
        progress.update(task, completed=t)
    assert str(TimeColumn().render(progress.tasks[0])) == "· 0:04 elapsed · 0:06 left"
    now[0] = 3725.0
    assert "1:02:05 elapsed" in str(TimeColumn().render(progress.tasks[0]))


def test_a_count_bar_ends_with_the_time_elapsed_and_left(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "160")
    with CountProgress(4, label="indexing", unit="files", mode="always") as bar:
        bar.advance(2)
    lines = [line for line in shown(capsys.readouterr().err) if "indexing" in line]
    assert lines and all(re.search(r"· \d+:\d\d elapsed · (\?|\d+:\d\d) left$", x) for x in lines)


def test_a_bar_of_episodes_fills_step_by_step_and_shows_the_steps() -> None:
    tally = StepTally()
    progress = StepProgress(tally, total_episodes=2, max_steps=4, mode="never")
    with progress:
        progress.step(result(7, 0))
        progress.step(result(7, 1))
        assert progress.position == 0.5  # half of episode 7's share: 2 of at most 4 steps
        progress.step(result(8, 0))
        assert progress.position == 0.75
        progress.episode_done(7)  # it ended before its 4th step: its share fills at once
        assert progress.position == 1.25
        progress.episode_done(8)
        assert progress.position == 2.0


def test_a_bar_of_steps_counts_steps_whatever_the_episodes() -> None:
    progress = StepProgress(StepTally(), total_steps=10, total_episodes=None, max_steps=4)
    with progress:
        for step in range(3):
            progress.step(result(7, step))
        progress.episode_done(7)
        assert progress.position == 3


def test_simulate_with_one_episode_shows_its_steps_as_they_finish(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "200")
    done = knotlog(
        capsys, "simulate", "--episodes", "1", "--max-steps", "2", "--format", "jsonl",
        "--progress", "always",
    )  # fmt: skip
    assert done.code == 0
    states = [line for line in shown(done.err) if line.startswith("simulating")]
    assert any("0/1 episodes · 1 steps ·" in s for s in states), states
    assert all(re.search(r"elapsed · (\?|\d+:\d\d) left$", s) for s in states), states


def test_a_status_shows_a_spinner_its_text_and_the_time_elapsed_until_stopped(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "120")
    with Status("always", "features: finding the steps") as waiting:
        waiting.stop()
        print("after", flush=True)
    lines = shown(capsys.readouterr().err)
    assert any(re.search(r"features: finding the steps · 0:00 elapsed$", x) for x in lines)
    with Status("never", "nothing") as waiting:
        pass
    assert capsys.readouterr().err == ""


def test_features_shows_a_spinner_while_it_plans_then_its_bar(
    recorded_one_worker: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    logs = tmp_path / "logs"
    shutil.copytree(recorded_one_worker, logs)
    assert knotlog(capsys, "index", str(logs), "--progress", "never").code == 0
    monkeypatch.setenv("COLUMNS", "200")
    db = str(logs / "index.duckdb")
    done = knotlog(capsys, "features", "--db", db, "--kind", "traj", "--progress", "always")
    assert done.code == 0, done.err
    lines = shown(done.err)
    planning = [i for i, x in enumerate(lines) if "features: finding the steps of" in x]
    bar = [i for i, x in enumerate(lines) if re.match(r"features\b.*steps ·", x)]
    assert planning and bar and max(planning) < min(bar), lines


def test_train_and_predict_show_a_spinner_while_they_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    db, model = tmp_path / "index.duckdb", tmp_path / "model.knotlog-model"
    synthetic_index(db, "vfh")
    monkeypatch.setenv("COLUMNS", "200")
    train = ("train", "--db", str(db), "--features", "vfh", "--out", str(model), "--C", "1")
    done = knotlog(capsys, *train, "--progress", "always")
    assert done.code == 0, done.err
    assert any(
        re.search(rf"train: loading the vfh features of {re.escape(str(db))} and fitting · ", x)
        for x in shown(done.err)
    ), done.err
    done = knotlog(capsys, "predict", str(model), "--db", str(db), "--progress", "always")
    assert done.code == 0, done.err
    assert any(
        re.search(rf"predict: classifying the steps of {re.escape(str(db))} · \d+:\d\d elapsed", x)
        for x in shown(done.err)
    ), done.err
    assert knotlog(capsys, *train, "--progress", "never").err == ""


def test_review_shows_a_spinner_until_it_has_written_the_recording(
    recorded_one_worker: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    episode = sorted(recorded_one_worker.glob("episode-*.mcap"))[0]
    monkeypatch.setenv("COLUMNS", "300")
    rrd = tmp_path / "episode.rrd"
    done = knotlog(capsys, "review", str(episode), "--save", str(rrd), "--progress", "always")
    assert done.code == 0, done.err
    assert done.out.startswith(f"wrote {rrd}")
    assert any(f"review: reading {episode} into a recording · " in x for x in shown(done.err))


def test_record_on_ray_shows_a_spinner_while_it_connects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("ray")
    monkeypatch.setenv("COLUMNS", "300")
    out = tmp_path / "logs"  # nothing answers at port 1: refused before Ray starts
    args = ("record", "--out", str(out), "--episodes", "1", "--ray", "127.0.0.1:1")
    done = knotlog(capsys, *args, "--progress", "always")
    assert done.code == 1 and not out.exists()
    connecting = "ray: connecting to the Ray cluster at 127.0.0.1:1 · "
    assert any(connecting in line for line in shown(done.err))
    assert shown(done.err)[-1].startswith("knotlog: --ray: cannot connect to the Ray cluster at ")
