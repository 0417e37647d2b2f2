"""`knotlog query`: read-only SQL over the index, its formats and its one-line errors."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
from index_support import copy_episodes, rows
from knotlog_runner import knotlog, run_knotlog


@pytest.fixture(scope="module")
def db(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    logs = tmp_path_factory.mktemp("query") / "logs"
    copy_episodes(recorded_one_worker, logs)
    from knotlog.cli import main

    assert main(["index", str(logs)]) == 0
    return logs / "index.duckdb"


def test_formats(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    want = rows(db, "FROM label_counts")
    as_json = knotlog(capsys, "query", "FROM label_counts", "--db", str(db), "--format", "json")
    assert as_json.code == 0 and as_json.err == ""
    records = json.loads(as_json.out)
    assert [(r["label"], r["steps"], r["percent"]) for r in records] == want
    as_csv = knotlog(capsys, "query", "FROM label_counts", "--db", str(db), "--format", "csv")
    table = list(csv.reader(io.StringIO(as_csv.out)))
    assert table[0] == ["label", "steps", "percent"]
    assert [(r[0], int(r[1])) for r in table[1:]] == [(label, n) for label, n, _ in want]
    as_table = knotlog(capsys, "query", "SELECT * FROM episode_outcomes", "--db", str(db))
    lines = as_table.out.splitlines()
    assert lines[0].split()[:3] == ["episode_id", "path", "seed"]
    assert lines[-1] == f"({len(rows(db, 'FROM episodes'))} rows)"
    nested = knotlog(
        capsys, "query", "SELECT labels FROM episode_outcomes", "--db", str(db), "--format", "json"
    )
    assert all(isinstance(r["labels"], list) for r in json.loads(nested.out))


@pytest.mark.parametrize(
    "sql",
    [
        "DELETE FROM steps",
        "CREATE TABLE mine (a INTEGER)",
        "SELECT 1; DROP VIEW label_counts",
        "COPY steps TO 'steps.csv'",
    ],
)
def test_writes_are_refused(db: Path, sql: str, capsys: pytest.CaptureFixture[str]) -> None:
    before = rows(db, "SELECT count(*) FROM steps")
    run = knotlog(capsys, "query", sql, "--db", str(db))
    assert run.code == 2 and run.out == ""
    assert run.err.count("\n") == 1 and run.err.startswith("knotlog: refused: ")
    assert rows(db, "SELECT count(*) FROM steps") == before
    assert rows(db, "SELECT count(*) FROM label_counts") != [(0,)]


def test_sql_errors_are_one_line(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for sql in ("SELECT no_such_column FROM steps", "SELEC 1", "SELECT * FROM nowhere"):
        run = knotlog(capsys, "query", sql, "--db", str(db))
        assert run.code == 2 and run.err.count("\n") == 1 and "Traceback" not in run.err
    assert (
        "no_such_column"
        in knotlog(capsys, "query", "SELECT no_such_column FROM steps", "--db", str(db)).err
    )


def test_missing_index(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = knotlog(capsys, "query", "SELECT 1", "--db", str(tmp_path / "none.duckdb"))
    assert run.code == 1 and run.err.count("\n") == 1 and "knotlog index" in run.err
    assert not (tmp_path / "none.duckdb").exists()


def test_index_being_written_by_another_process(
    db: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import duckdb, sys, time; con = duckdb.connect(sys.argv[1]); "
            "print('ready', flush=True); time.sleep(120)",
            str(db),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "ready"
        run = knotlog(capsys, "query", "FROM label_counts", "--db", str(db))
        assert run.code == 1 and run.err.count("\n") == 1
        assert f"the index {db} is being written by another process" in run.err
        index_run = knotlog(capsys, "index", str(db.parent))
        assert index_run.code == 1 and "in use by another process" in index_run.err
    finally:
        holder.kill()
        holder.wait()
    assert knotlog(capsys, "query", "FROM label_counts", "--db", str(db)).code == 0


def test_the_knotlog_program(db: Path) -> None:
    """Both commands through the installed entry point's module, with no traceback."""
    done = run_knotlog(
        "query",
        "SELECT count(*) AS n FROM episodes",
        "--db",
        str(db),
        "--format",
        "csv",
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["n", str(rows(db, "SELECT count(*) FROM episodes")[0][0])]
    listed = run_knotlog("--help", timeout=60)
    assert "index" in listed.stdout and "query" in listed.stdout
