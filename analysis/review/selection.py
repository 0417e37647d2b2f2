"""The steps an SQL condition selects from the index (`--db FILE --where COND`), and an
episode file's id in the index. The database is opened by `readonly_sql.connect` (read-only,
no file outside it, settings locked), and the condition is parsed as one SQL expression,
never pasted into a statement."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import duckdb

from knotlog.analysis import readonly_sql
from knotlog.analysis.index import keys
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened


@dataclass(frozen=True)
class SelectedStep:
    episode_id: int
    step: int
    path: Path  # the episode file, resolved against the database's folder


def connect(db_path: Path) -> duckdb.DuckDBPyConnection:
    """Locked down and read-only; one-line errors for a missing index or one being written."""
    con = readonly_sql.connect(db_path)
    tables = {row[0] for row in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
    if not {"episodes", "steps"} <= tables:
        con.close()
        raise KnotlogError(f"{db_path} is not a knotlog index; make one with `knotlog index`")
    return con


def select(con: duckdb.DuckDBPyConnection, db_path: Path, where: str) -> list[SelectedStep]:
    """The steps for which `where` (an SQL condition on the `steps` table's columns) holds,
    by episode_id then step. A condition that is not one expression, or fails, raises
    `readonly_sql.SqlError` (DuckDB's message)."""
    if not where.strip():
        raise readonly_sql.SqlError("--where needs a condition, e.g. \"label = 'failure'\"")
    # A first parse only to name the break-out in the message: the condition wrapped as a
    # WHERE clause must still be one statement ("1=1); DROP TABLE steps; SELECT (1" is three).
    try:
        wrapped = con.extract_statements(f"SELECT 1 FROM steps WHERE ({where}\n)")
    except duckdb.Error:
        wrapped = []  # a syntax error: the expression parser below says where
    if len(wrapped) > 1:
        raise readonly_sql.SqlError(
            f"refused: --where takes one SQL condition, and {where!r} makes "
            f"{len(wrapped)} statements of it"
        )
    try:
        # DuckDB parses a relation's filter as one expression (no clause, no statement).
        matching = con.table("steps").filter(where).project("episode_id, step")
        paths = con.table("episodes").project("episode_id, path")
        joined = matching.join(paths, "episode_id").project("episode_id, step, path")
        rows = joined.order("episode_id, step").fetchall()
    except duckdb.ParserException as e:
        message = flattened(e)
        raise readonly_sql.SqlError(f"--where {where!r} is not one SQL condition: {message}") from e
    except duckdb.Error as e:
        raise readonly_sql.sql_error(e) from e
    folder = db_path.resolve().parent
    return [SelectedStep(int(e), int(s), keys.file_path(p, folder)) for e, s, p in rows]


def episode_id_of(con: duckdb.DuckDBPyConnection, db_path: Path, episode: Path) -> int | None:
    """The id the index gave this episode file, or None when it is not indexed."""
    folder, wanted = db_path.resolve().parent, episode.resolve()
    for episode_id, path in con.execute("SELECT episode_id, path FROM episodes").fetchall():
        if keys.file_path(path, folder).resolve() == wanted:
            return int(episode_id)
    return None
