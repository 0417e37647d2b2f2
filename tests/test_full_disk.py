"""A full disk is one line and leaves no half-written file: `index` keeps the index as it
was (or makes none), `review --save` leaves no truncated .rrd, and every output written
through `knotlog.core.output_files` is either complete under its final name or absent.

The disk is a small tmpfs mounted by the test, so these need root (they skip otherwise).
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from disk_support import tmpfs
from index_support import copy_episodes, rows, snapshot
from knotlog_runner import knotlog, run_knotlog

from knotlog.core import output_files
from knotlog.core.errors import KnotlogError

DISK_SIZE = "8m"


@pytest.fixture
def disk(tmp_path: Path) -> Iterator[Path]:
    """An empty tmpfs of `DISK_SIZE`, unmounted after the test."""
    with tmpfs(tmp_path / "disk", size=DISK_SIZE) as where:
        yield where


def fill(folder: Path) -> Path:
    """A file that takes every byte left on `folder`'s disk."""
    filler = folder / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        for size in (1 << 20, 1 << 12, 1):
            try:
                while os.write(fd, b"\0" * size):
                    pass
            except OSError as e:
                assert e.errno == errno.ENOSPC
    finally:
        os.close(fd)
    return filler


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def one_line(run_err: str) -> str:
    assert run_err.count("\n") == 1 and run_err.startswith("knotlog: "), run_err
    assert "Traceback" not in run_err
    return run_err


def test_index_on_a_full_disk_is_one_line_and_leaves_the_index_as_it_was(
    recorded_one_worker: Path, disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = disk / "logs"
    copy_episodes(recorded_one_worker, logs, 1)
    db = logs / "index.duckdb"
    assert knotlog(capsys, "index", str(logs)).code == 0
    before = snapshot(db)
    copy_episodes(recorded_one_worker, logs, 3)  # two more files to index
    filler = fill(disk)
    run = knotlog(capsys, "index", str(logs))
    assert run.code == 1 and run.out == ""
    assert one_line(run.err).startswith(f"knotlog: cannot write to the index {db}: ")
    assert "No space left on device" in run.err
    filler.unlink()
    assert snapshot(db) == before  # it opens, with its rows as they were
    assert leftovers(logs) == []
    again = knotlog(capsys, "index", str(logs))
    assert again.code == 0 and "indexed    2" in again.out
    assert rows(db, "SELECT count(*) FROM episodes") == [(3,)]


def test_a_new_index_on_a_full_disk_is_one_line_and_leaves_no_file(
    recorded_one_worker: Path, disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = disk / "logs"
    copy_episodes(recorded_one_worker, logs)
    fill(disk)
    run = knotlog(capsys, "index", str(logs))
    assert run.code == 1 and run.out == ""
    assert one_line(run.err).startswith(f"knotlog: cannot open the index {logs}/index.duckdb: ")
    assert run.err.endswith("No space left on device\n")
    assert sorted(p.name for p in logs.iterdir()) == sorted(
        p.name for p in recorded_one_worker.glob("*.mcap")
    )


def test_features_on_a_full_disk_is_one_line_and_leaves_the_index_as_it_was(
    recorded_one_worker: Path, disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = disk / "logs"
    copy_episodes(recorded_one_worker, logs)
    db = logs / "index.duckdb"
    assert knotlog(capsys, "index", str(logs)).code == 0
    before = snapshot(db)
    filler = fill(disk)
    run = knotlog(capsys, "features", "--db", str(db), "--kind", "traj")
    assert run.code == 1 and run.out == ""
    assert one_line(run.err).startswith(f"knotlog: cannot write to the index {db}: ")
    filler.unlink()
    assert snapshot(db) == before
    assert knotlog(capsys, "features", "--db", str(db), "--kind", "traj").code == 0


def test_review_save_on_a_full_disk_is_one_line_and_leaves_no_rrd(
    recorded_one_worker: Path, disk: Path
) -> None:
    rrd = disk / "review.rrd"
    rrd.write_bytes(b"the previous review")
    fill(disk)
    # In a process of its own, with a timeout: rerun once hung on a full disk.
    run = run_knotlog("review", str(recorded_one_worker / "episode-2.mcap"), "--save", str(rrd))
    assert run.returncode == 1 and run.stdout == ""
    assert one_line(run.stderr).startswith(f"knotlog: cannot write {rrd}: ")
    assert rrd.read_bytes() == b"the previous review"
    assert leftovers(disk) == []


def test_an_output_file_is_complete_under_its_name_or_not_written(disk: Path) -> None:
    report = disk / "report" / "report.md"
    output_files.write_text(report, "old report\n")
    assert report.read_text() == "old report\n"
    fill(disk)
    with pytest.raises(KnotlogError) as failed:
        output_files.write_text(report, "x" * 100_000)
    assert str(failed.value) == f"cannot write {report}: No space left on device"
    assert report.read_text() == "old report\n"
    assert leftovers(report.parent) == []
