"""`knotlog index` run again: unchanged files skipped, changed ones re-indexed, deleted
ones removed, and the same tables every time."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from index_support import copy_episodes, recorded, rows, snapshot
from knotlog_runner import knotlog

from knotlog.analysis.index import indexer


def test_second_run_skips_everything_and_changes_nothing(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = copy_episodes(recorded_one_worker, tmp_path / "logs")
    db = tmp_path / "logs" / "index.duckdb"
    assert knotlog(capsys, "index", str(tmp_path / "logs")).code == 0
    before = snapshot(db)
    again = knotlog(capsys, "index", str(tmp_path / "logs"))
    assert again.code == 0
    assert "indexed    0" in again.out and f"skipped    {len(files)} unchanged" in again.out
    assert snapshot(db) == before


def test_touched_changed_and_deleted_files(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    first, second, third = copy_episodes(recorded_one_worker, logs)[:3]
    db = logs / "index.duckdb"
    assert knotlog(capsys, "index", str(logs)).code == 0
    ids = dict(rows(db, "SELECT path, episode_id FROM episodes"))

    os.utime(first, ns=(1_000_000_000, 1_000_000_000))  # same content, new mtime
    shutil.copyfile(third, second)  # new content under an indexed name
    third.unlink()
    run = knotlog(capsys, "index", str(logs))
    assert run.code == 0
    assert "indexed    1" in run.out and "skipped    1 unchanged" in run.out
    assert "removed    1 deleted" in run.out
    assert rows(db, f"SELECT mtime_ns FROM episodes WHERE path = '{first.name}'") == [
        (1_000_000_000,)
    ]
    want = recorded(second)
    assert rows(db, f"SELECT episode_id, seed FROM episodes WHERE path = '{second.name}'") == [
        (ids[second.name], want.seed)
    ]
    gone = ids[third.name]
    for table in ("episodes", "steps", "trajectories", "channels"):
        assert rows(db, f"SELECT count(*) FROM {table} WHERE episode_id = {gone}") == [(0,)]
    ((steps,),) = rows(db, "SELECT count(*) FROM steps")
    assert steps == len(recorded(first).steps) + len(want.steps)
    assert snapshot(db) == (knotlog(capsys, "index", str(logs)) and snapshot(db))


def test_many_files_in_several_transactions_and_workers(
    recorded_one_worker: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """70 files (copies: their seeds repeat), committed 16 at a time; two workers give
    the same tables as one."""
    files = copy_episodes(recorded_one_worker, tmp_path / "logs" / "nested", 70)
    monkeypatch.setattr(indexer, "BATCH_FILES", 16)
    one, two = tmp_path / "one.duckdb", tmp_path / "two.duckdb"
    assert knotlog(capsys, "index", str(tmp_path / "logs"), "--db", str(one)).code == 0
    run = knotlog(capsys, "index", str(tmp_path / "logs"), "--db", str(two), "--workers", "2")
    assert run.code == 0 and "indexed    70" in run.out
    assert snapshot(one) == snapshot(two)
    originals = [recorded(p) for p in files[:3]]
    steps = sum(len(originals[i % 3].steps) for i in range(len(files)))
    assert rows(one, "SELECT count(*) FROM steps") == [(steps,)]
    assert rows(one, "SELECT count(DISTINCT episode_id) FROM trajectories") == [(70,)]
