"""The index database, opened for writing: its schema, what it already holds, and
batched transactions of whole files.

A batch holds complete files only (a file that failed to scan contributes an
`index_errors` row and nothing else), and is written in one transaction: every file's
rows are in the index entirely or not at all. Rows go in through Arrow
(`INSERT INTO t SELECT * FROM <arrow table>`), never row by row.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import pyarrow as pa

from knotlog.analysis.index import database, rows, tables, views
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened, printable


@dataclass(frozen=True)
class Known:
    """A file the index already holds, as episode rows or as an error row."""

    episode_id: int | None  # None: an index_errors row
    size_bytes: int
    mtime_ns: int
    content_hash: str | None
    clouds: bool
    kind: str | None = None  # an index_errors row's


@dataclass
class Batch:
    episodes: list[rows.EpisodeParts] = field(default_factory=list)  # made Arrow when written
    errors: list[tuple[str, str, str, int, int, str | None]] = field(default_factory=list)
    replaced_ids: list[int] = field(default_factory=list)  # episodes whose rows go first
    replaced_paths: list[str] = field(default_factory=list)  # error rows that go first
    mtimes: list[tuple[str, int]] = field(default_factory=list)  # unchanged content, new mtime
    n_rows: int = 0

    def add(self, parts: rows.EpisodeParts) -> None:
        self.episodes.append(parts)
        self.n_rows += parts.n_rows

    def __len__(self) -> int:
        return len(self.episodes) + len(self.errors)


def open_for_writing(path: Path, *, shown: Path | None = None) -> duckdb.DuckDBPyConnection:
    """The index at `path` (made if missing), with its tables; messages name `shown`
    (default `path`: another name for a temporary file)."""
    shown = path if shown is None else shown
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise KnotlogError(f"cannot open the index {printable(shown)}: {flattened(e)}") from e
    con = database.connect(path, shown=shown)
    try:
        with database.transaction(con):
            _create_tables(con)
    except duckdb.Error as e:
        con.close()
        raise database.write_failed(shown, e) from e
    return con


def _create_tables(con: duckdb.DuckDBPyConnection) -> None:
    con.execute(tables.INDEX_INFO_DDL)
    found = con.execute("SELECT value FROM index_info WHERE key = 'format'").fetchall()
    if found != [(tables.INDEX_FORMAT,)]:  # new, or of another format: (re)built
        for name in views.VIEWS:
            con.execute(f"DROP VIEW IF EXISTS {name}")
        for table in tables.ALL_TABLES:
            con.execute(f"DROP TABLE IF EXISTS {table.name}")
        con.execute("DELETE FROM index_info")
        con.execute("INSERT INTO index_info VALUES ('format', ?)", [tables.INDEX_FORMAT])
    for table in tables.ALL_TABLES:
        con.execute(table.ddl())
    # An index made before a table's added columns gets them here (NULL in its rows).
    existing: dict[str, set[str]] = {}
    query = (
        "SELECT table_name, column_name FROM duckdb_columns() "
        "WHERE database_name = current_database() AND schema_name = 'main'"
    )
    for name, column in con.execute(query).fetchall():
        existing.setdefault(name, set()).add(column)
    for table in tables.ALL_TABLES:
        for statement in table.upgrade(existing[table.name]):
            con.execute(statement)
    for statement in views.create_statements():
        con.execute(statement)


def known_files(con: duckdb.DuckDBPyConnection) -> dict[str, Known]:
    known: dict[str, Known] = {}
    query = "SELECT path, size_bytes, mtime_ns, content_hash, kind FROM index_errors"
    for path, size, mtime, digest, kind in con.execute(query).fetchall():
        known[path] = Known(None, size, mtime, digest, False, kind)
    query = "SELECT path, episode_id, size_bytes, mtime_ns, content_hash, clouds FROM episodes"
    for path, episode_id, size, mtime, digest, clouds in con.execute(query).fetchall():
        known[path] = Known(episode_id, size, mtime, digest, clouds)
    return known


def next_episode_id(con: duckdb.DuckDBPyConnection) -> int:
    row = con.execute("SELECT coalesce(max(episode_id), 0) + 1 FROM episodes").fetchone()
    return int(row[0]) if row else 1


def write(con: duckdb.DuckDBPyConnection, batch: Batch) -> None:
    """The batch, in one transaction."""
    with database.transaction(con):
        _delete(con, batch.replaced_ids, batch.replaced_paths)
        if batch.episodes:
            # One Arrow table per table and batch, one chunk per column: DuckDB scans an
            # Arrow table record batch by record batch, and one per file costs more than
            # its rows.
            new = rows.tables_of(batch.episodes)
            for table in tables.EPISODE_TABLES:
                if new[table.name].num_rows:
                    _insert(con, table.name, new[table.name])
        if batch.errors:
            _insert(con, tables.INDEX_ERRORS.name, _error_table(batch.errors))
        if batch.mtimes:
            paths, mtimes = zip(*batch.mtimes, strict=True)
            changes = pa.table({"path": list(paths), "mtime_ns": pa.array(mtimes, pa.int64())})
            con.register("mtime_changes", changes)
            for name in (tables.EPISODES.name, tables.INDEX_ERRORS.name):
                con.execute(
                    f"UPDATE {name} SET mtime_ns = c.mtime_ns FROM mtime_changes c "
                    f"WHERE {name}.path = c.path"
                )
            con.unregister("mtime_changes")


def remove(con: duckdb.DuckDBPyConnection, episode_ids: list[int], paths: list[str]) -> None:
    """Rows of deleted files, in one transaction."""
    with database.transaction(con):
        _delete(con, episode_ids, paths)


def _delete(con: duckdb.DuckDBPyConnection, episode_ids: list[int], paths: list[str]) -> None:
    if episode_ids:
        con.register("gone_ids", pa.table({"episode_id": pa.array(episode_ids, pa.int64())}))
        for table in tables.EPISODE_TABLES:
            con.execute(
                f"DELETE FROM {table.name} WHERE episode_id IN (SELECT episode_id FROM gone_ids)"
            )
        con.unregister("gone_ids")
    if paths:
        con.register("gone_paths", pa.table({"path": pa.array(paths, pa.string())}))
        con.execute("DELETE FROM index_errors WHERE path IN (SELECT path FROM gone_paths)")
        con.unregister("gone_paths")


def _insert(con: duckdb.DuckDBPyConnection, name: str, table: pa.Table) -> None:
    con.register("incoming", table)
    try:
        con.execute(f"INSERT INTO {name} SELECT * FROM incoming")
    finally:
        con.unregister("incoming")


def _error_table(errors: list[tuple[str, str, str, int, int, str | None]]) -> pa.Table:
    columns = list(zip(*errors, strict=True))
    schema = tables.INDEX_ERRORS.schema
    return pa.Table.from_arrays(
        [pa.array(c, type=f.type) for c, f in zip(columns, schema, strict=True)], schema=schema
    )


def counts(con: duckdb.DuckDBPyConnection) -> dict[str, int]:
    out = {}
    for table in tables.ALL_TABLES:
        row = con.execute(f"SELECT count(*) FROM {table.name}").fetchone()
        out[table.name] = int(row[0]) if row else 0
    return out
