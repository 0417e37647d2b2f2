"""The guard in the index: a guarded recording's `guard` metadata key in `episodes` and
each step's `GuardChoice` in `steps`, NULL for unguarded files, and an index made before
those columns upgraded in place. What the files hold is read with the mcap library and
the message classes, not with the indexer's code."""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path

import duckdb
import pytest
from guard_support import save_model, synthetic_model
from index_support import recorded, rewritten, rows
from knotlog_runner import knotlog
from mcap.reader import make_reader

from knotlog.analysis.index import tables

SHORT = ("--episodes", "1", "--max-steps", "2", "--seed", "5", "--progress", "never")
EPISODE_GUARD = ("guard_model_sha256", "guard_kind", "guard_candidates", "guard_threshold")
STEP_GUARD = (
    "guard_chosen",
    "guard_predicted",
    "guard_probability",
    "guard_candidates",
    "guard_candidate_probabilities",
)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(a folder of one episode recorded with a guard of 2 candidates and threshold 0,
    which never gives up; a folder of the same episode recorded unguarded)."""
    base = tmp_path_factory.mktemp("index-guard")
    model = save_model(synthetic_model("traj"), base / "traj.knotlog-model")
    from knotlog.cli import main

    guarded, unguarded = base / "guarded", base / "unguarded"
    guard = ("--guard", str(model), "--candidates", "2", "--threshold", "0")
    assert main(["record", "--out", str(guarded), *guard, *SHORT]) == 0
    assert main(["record", "--out", str(unguarded), *SHORT]) == 0
    return guarded, unguarded


def episode_file(folder: Path) -> Path:
    (path,) = folder.glob("*.mcap")
    return path


def guard_key(path: Path) -> str | None:
    with open(path, "rb") as f:
        meta = next(m for m in make_reader(f).iter_metadata() if m.name == "episode")
    return meta.metadata.get("guard")


def indexed(folder: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    run = knotlog(capsys, "index", str(folder))
    assert run.code == 0 and run.err == "", run.err
    return folder / "index.duckdb"


def step_guards(db: Path) -> list[tuple[object, ...]]:
    return rows(db, f"SELECT {', '.join(STEP_GUARD)} FROM steps ORDER BY episode_id, step")


def test_a_guarded_files_steps_hold_each_guard_choice_as_logged(
    recordings: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "logs"
    shutil.copytree(recordings[0], folder)
    db = indexed(folder, capsys)
    logged = recorded(episode_file(folder)).steps
    assert logged and all(s.HasField("guard") for s in logged)
    got = step_guards(db)
    assert len(got) == len(logged)
    for (chosen, predicted, p, n, candidates), step in zip(got, logged, strict=True):
        g = step.guard
        assert (chosen, predicted, n) == (g.chosen, g.predicted, 2)
        assert p == g.probability  # the double as logged, bit for bit
        assert len(candidates) == 2
        for stored, want in zip(candidates, g.candidate_probabilities, strict=True):
            assert stored == want or (math.isnan(stored) and math.isnan(want))
        assert candidates[chosen] == p  # the probability of the candidate that ran


def test_a_guarded_files_episode_row_holds_its_guard_metadata_key(
    recordings: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "logs"
    shutil.copytree(recordings[0], folder)
    db = indexed(folder, capsys)
    key = guard_key(episode_file(folder))
    assert key is not None
    want = json.loads(key)
    ((sha256, kind, candidates, threshold),) = rows(
        db, f"SELECT {', '.join(EPISODE_GUARD)} FROM episodes"
    )
    model = recordings[0].parent / "traj.knotlog-model"
    assert sha256 == hashlib.sha256(model.read_bytes()).hexdigest() == want["model_sha256"]
    assert (kind, candidates, threshold) == ("traj", 2, 0.0)
    assert (want["model_kind"], want["candidates"], want["threshold"]) == ("traj", 2, 0)


def test_an_unguarded_file_gives_null_in_every_guard_column(
    recordings: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "logs"
    shutil.copytree(recordings[1], folder)
    assert guard_key(episode_file(folder)) is None
    db = indexed(folder, capsys)
    steps = step_guards(db)
    assert steps and all(row == (None,) * len(STEP_GUARD) for row in steps)
    assert rows(db, f"SELECT {', '.join(EPISODE_GUARD)} FROM episodes") == [(None,) * 4]


@pytest.mark.parametrize(
    "key",
    [
        "not json",
        "[1, 2]",
        '{"model_sha256": 7, "model_kind": null, "candidates": true, "threshold": "0.5"}',
        '{"candidates": 99999999999, "threshold": 1' + "0" * 400 + "}",
        "[" * 100_000,
    ],
)
def test_a_guard_key_that_is_not_what_it_should_be_reads_null_in_a_file_indexed_as_ok(
    key: str, recordings: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "logs"
    folder.mkdir()
    data = episode_file(recordings[1]).read_bytes()
    (folder / "episode-odd.mcap").write_bytes(rewritten(data, metadata={"guard": key}))
    db = indexed(folder, capsys)
    assert rows(db, f"SELECT status, {', '.join(EPISODE_GUARD)} FROM episodes") == [
        ("ok", None, None, None, None)
    ]


def test_an_index_made_before_the_guard_columns_gets_them_in_place_and_is_queried(
    recordings: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "logs"
    shutil.copytree(recordings[1], folder)
    db = indexed(folder, capsys)
    con = duckdb.connect(str(db))  # the layout of an index made before the columns
    for table, columns in (("steps", STEP_GUARD), ("episodes", EPISODE_GUARD)):
        for column in columns:
            con.execute(f"ALTER TABLE {table} DROP COLUMN {column}")
    con.close()
    before = rows(db, "SELECT episode_id, step, label FROM steps ORDER BY step")

    old = knotlog(capsys, "query", "SELECT count(*) AS n FROM episode_outcomes", "--db", str(db))
    assert old.code == 0 and old.err == ""  # queried as it was, before it is upgraded
    shutil.copy(episode_file(recordings[0]), folder / "episode-guarded.mcap")
    run = knotlog(capsys, "index", str(folder))
    assert run.code == 0 and run.err == "", run.err
    assert "indexed    1" in run.out and "skipped    1" in run.out, run.out

    for table in (tables.STEPS, tables.EPISODES):  # the columns of a new index, in order
        described = rows(db, f"SELECT column_name FROM (DESCRIBE {table.name})")
        assert [name for (name,) in described] == table.schema.names
    assert rows(db, "SELECT episode_id, step, label FROM steps WHERE guard_chosen IS NULL "
                    "ORDER BY step") == before  # fmt: skip
    ((guarded_steps,),) = rows(db, "SELECT count(*) FROM steps WHERE guard_candidates = 2")
    assert guarded_steps == len(recorded(episode_file(recordings[0])).steps)
    assert rows(db, "SELECT guard_kind FROM episodes ORDER BY guard_kind NULLS FIRST") == [
        (None,),
        ("traj",),
    ]
    calibration = knotlog(
        capsys,
        "query",
        "SELECT e.guard_kind, round(s.guard_probability, 1) AS p, count(*) AS steps, "
        "avg((s.label = s.attempted)::INT) AS accomplished FROM steps s "
        "JOIN episodes e USING (episode_id) WHERE s.guard_probability IS NOT NULL GROUP BY ALL",
        "--db",
        str(db),
    )
    assert calibration.code == 0 and "traj" in calibration.out, calibration.err
