"""The steps an SQL condition selects from the index (`--db FILE --where COND`), and an
episode file's id in the index. The database is opened read-only."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import duckdb

from analysis import query
from recorder.exceptions import KnotlogError


@dataclass(frozen=True)
class SelectedStep:
    episode_id: int
    step: int
    path: Path  # the episode file, resolved against the database's folder


def connect(db_path: Path) -> duckdb.DuckDBPyConnection:
    """Read-only; one-line errors for a missing index or one being written."""
    con = query.connect(db_path)
    tables = {row[0] for row in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
    if not {"episodes", "steps"} <= tables:
        con.close()
        raise KnotlogError(f"{db_path} is not a knotlog index; make one with `knotlog index`")
    return con


def select(con: duckdb.DuckDBPyConnection, db_path: Path, where: str) -> list[SelectedStep]:
    """The steps for which `where` (an SQL condition on the `steps` table's columns) holds,
    by episode_id then step. A bad condition raises `query.SqlError` (DuckDB's message)."""
    if not where.strip():
        raise query.SqlError("--where needs a condition, e.g. \"label = 'failure'\"")
    sql = (
        "SELECT m.episode_id, m.step, e.path FROM "
        f"(SELECT episode_id, step FROM steps WHERE ({where})\n) AS m "
        "JOIN episodes AS e USING (episode_id) ORDER BY m.episode_id, m.step"
    )
    try:
        rows = con.execute(sql).fetchall()
    except duckdb.Error as e:
        raise query.SqlError(" ".join(str(e).split())) from e
    folder = db_path.resolve().parent
    return [SelectedStep(int(e), int(s), folder / p) for e, s, p in rows]


def episode_id_of(con: duckdb.DuckDBPyConnection, db_path: Path, episode: Path) -> int | None:
    """The id the index gave this episode file, or None when it is not indexed."""
    folder, wanted = db_path.resolve().parent, episode.resolve()
    for episode_id, path in con.execute("SELECT episode_id, path FROM episodes").fetchall():
        if (folder / path).resolve() == wanted:
            return int(episode_id)
    return None
