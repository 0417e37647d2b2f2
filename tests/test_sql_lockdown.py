"""SQL a user wrote cannot change anything: `knotlog query` and `review --where` on the
locked read-only connection of `knotlog.analysis.readonly_sql`. Each refusal is one line, exit
status 2, with the index's bytes unchanged and no file written."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from index_support import copy_episodes, rows, snapshot
from knotlog_runner import knotlog

from knotlog.cli import main


@pytest.fixture(scope="module")
def db(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    logs = tmp_path_factory.mktemp("lockdown") / "logs"
    copy_episodes(recorded_one_worker, logs)
    assert main(["index", str(logs), "--progress", "never"]) == 0
    return logs / "index.duckdb"


def _digest(db: Path) -> str:
    return hashlib.sha256(db.read_bytes()).hexdigest()


def _refused(
    capsys: pytest.CaptureFixture[str], db: Path, *args: str, rows_too: bool = False
) -> str:
    """The one line `knotlog` printed, after checking it refused and changed nothing: the
    index's bytes, no file (a write-ahead log) beside it and, with `rows_too`, every row."""
    before, files = _digest(db), sorted(db.parent.iterdir())
    tables = snapshot(db) if rows_too else None
    run = knotlog(capsys, *args)
    assert run.code == 2 and run.out == "", run
    assert run.err.count("\n") == 1 and "Traceback" not in run.err, run.err
    assert _digest(db) == before and sorted(db.parent.iterdir()) == files
    assert tables is None or snapshot(db) == tables
    return run.err


def test_query_refuses_two_import_databases_that_attach_the_index_read_write(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The issue's chain: the first IMPORT DATABASE makes a scratch database the default and
    detaches the index, the second attaches the index read-write and deletes from it."""
    detach, attach = tmp_path / "detach", tmp_path / "attach"
    for folder in (detach, attach):
        folder.mkdir()
        (folder / "load.sql").write_text("")
    (detach / "schema.sql").write_text(
        f"ATTACH '{tmp_path / 'scratch.duckdb'}' AS scratch (READ_WRITE);\n"
        'USE scratch;\nDETACH "index";\n'
    )
    (attach / "schema.sql").write_text(
        f"ATTACH '{db}' AS w (READ_WRITE);\n"
        "DELETE FROM w.steps WHERE step > 0;\nDROP TABLE w.index_errors;\n"
    )
    sql = f"IMPORT DATABASE '{detach}'; IMPORT DATABASE '{attach}'; SELECT 1"
    err = _refused(capsys, db, "query", sql, "--db", str(db), rows_too=True)
    assert err.startswith("knotlog: refused: IMPORT DATABASE; only SELECT, ")
    assert not (tmp_path / "scratch.duckdb").exists()


@pytest.mark.parametrize(
    "explained",
    [
        "COPY steps TO '{out}'",
        "CREATE TEMP TABLE t AS SELECT 1",
        "INSTALL x FROM 'http://127.0.0.1:9/'",  # DuckDB's LOAD statement
        "SET threads = 1",
    ],
)
@pytest.mark.parametrize("explain", ["EXPLAIN ANALYZE", "EXPLAIN (ANALYZE)", "EXPLAIN"])
def test_query_refuses_explain_of_anything_but_a_select(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], explain: str, explained: str
) -> None:
    out = tmp_path / "x.csv"
    sql = f"{explain} {explained.format(out=out)}"
    kind = "LOAD" if explained.startswith("INSTALL") else explained.split(maxsplit=1)[0]
    for allow in ((), ("--allow-files",)):
        err = _refused(capsys, db, "query", sql, "--db", str(db), *allow)
        assert err.startswith(f"knotlog: refused: EXPLAIN of {kind}; only SELECT, "), err
        assert not out.exists()


@pytest.mark.parametrize(
    ("sql", "refused"),
    [
        ("SET threads = 1", "SET statement"),
        ("RESET lock_configuration", "RESET (a SET statement)"),
        ("PRAGMA threads = 1", "PRAGMA (a SET statement)"),
        ("CREATE TEMP TABLE t AS SELECT 1", "CREATE statement"),
        ("INSTALL x FROM 'http://127.0.0.1:9/'", "INSTALL (a LOAD statement)"),
        ("LOAD httpfs", "LOAD statement"),
        ("ATTACH '{tmp}/a.duckdb' AS a", "ATTACH statement"),
        ("EXPORT DATABASE '{tmp}/export'", "EXPORT statement"),
        ("COPY steps TO '{tmp}/steps.csv'", "COPY statement"),
        ("COPY FROM DATABASE a TO b", "COPY FROM"),
        ("PRAGMA enable_profiling", "PRAGMA enable_profiling"),
        ("PRAGMA \"import_database\"('{tmp}')", 'PRAGMA "import_database"'),
        ("UPDATE EXTENSIONS", "UPDATE EXTENSIONS"),
        ('SELECT 1; DETACH "index"', "DETACH statement"),
    ],
)
def test_query_refuses_what_could_write_load_or_change_a_setting(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], sql: str, refused: str
) -> None:
    for allow in ((), ("--allow-files",)):
        err = _refused(capsys, db, "query", sql.format(tmp=tmp_path), "--db", str(db), *allow)
        assert err.startswith(f"knotlog: refused: {refused}; only SELECT, "), err
        assert list(tmp_path.iterdir()) == []


def test_query_settings_are_locked_even_for_table_functions(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sql = f"CALL enable_logging(storage = 'file', storage_path = '{tmp_path}/log')"
    err = _refused(capsys, db, "query", sql, "--db", str(db), "--allow-files")
    assert err.startswith("knotlog: refused: settings are locked here ")
    assert list(tmp_path.iterdir()) == []


def test_files_are_read_only_by_query_with_allow_files(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = tmp_path / "ids.csv"
    table.write_text("episode_id\n1\n2\n")
    sql = f"SELECT sum(episode_id) AS total FROM read_csv('{table}')"
    err = _refused(capsys, db, "query", sql, "--db", str(db))
    assert err.startswith("knotlog: refused: Permission Error: ")
    assert err.rstrip().endswith(
        "`knotlog query --allow-files` reads files (and never writes them)"
    )
    where = f"episode_id IN (SELECT episode_id FROM read_csv('{table}'))"
    out = tmp_path / "x.rrd"
    err = _refused(capsys, db, "review", "--db", str(db), "--where", where, "--save", str(out))
    assert err.startswith("knotlog: refused: Permission Error: "), err
    run = knotlog(capsys, "query", sql, "--db", str(db), "--allow-files", "--format", "csv")
    assert run.code == 0 and run.out.splitlines() == ["total", "3"], run


def test_query_runs_reads_of_every_allowed_kind(
    db: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _digest(db)
    n_steps = rows(db, "SELECT count(*) FROM steps")[0][0]
    for sql in (
        "PRAGMA show_tables",
        "PRAGMA table_info('steps')",
        "PRAGMA /* a comment */ database_size",
        "CALL pragma_version()",
        "DESCRIBE steps",
        "EXPLAIN SELECT * FROM steps",
        "EXPLAIN ANALYZE SELECT count(*) FROM steps",
        "WITH s AS (FROM steps) SELECT count(*) FROM s",
    ):
        run = knotlog(capsys, "query", sql, "--db", str(db))
        assert run.code == 0 and run.err == "", (sql, run.err)
    counted = knotlog(capsys, "query", "SELECT count(*) AS n FROM steps", "--db", str(db))
    assert counted.out.splitlines()[2].strip() == str(n_steps)
    assert _digest(db) == before


@pytest.mark.parametrize(
    "where",
    [
        "1=1); DROP TABLE steps; SELECT (1",
        # Shaped for the statement the condition used to be pasted into: it closed that
        # statement, detached the read-only index, attached it read-write and dropped steps.
        "1=0)) AS m JOIN episodes AS e USING (episode_id); "
        "ATTACH '{tmp}/s.duckdb' AS s (READ_WRITE); USE s; DETACH \"index\"; "
        "ATTACH '{db}' AS w (READ_WRITE); DROP TABLE w.steps; "
        "SELECT m.episode_id, m.step, e.path FROM (SELECT 1 AS episode_id, 1 AS step",
    ],
)
def test_review_refuses_a_where_that_closes_its_parentheses_and_appends_statements(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    where = where.format(tmp=tmp_path, db=db)
    out = tmp_path / "x.rrd"
    args = ("review", "--db", str(db), "--where", where, "--save", str(out))
    err = _refused(capsys, db, *args, rows_too=True)
    assert err.startswith(
        (
            "knotlog: refused: --where takes one SQL condition, and ",
            f"knotlog: --where {where!r} is not one SQL condition: ",
        )
    ), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "where", ["1=1 ORDER BY 1", "1=1) ORDER BY (1", "1=1; DROP TABLE steps", "label = 'x', 1"]
)
def test_review_takes_where_as_one_expression_only(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    out = tmp_path / "x.rrd"
    err = _refused(capsys, db, "review", "--db", str(db), "--where", where, "--save", str(out))
    assert err.startswith(f"knotlog: --where {where!r} is not one SQL condition: "), err
    assert not out.exists()
