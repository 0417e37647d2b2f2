"""What every command that opens the index database shares: the name DuckDB is given
for its path, the connection with its one-line errors, and transactions that end cleanly
when a write fails."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import duckdb
import pyarrow as pa

from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened, located, printable


def database_name(path: Path) -> str:
    """`path` as DuckDB takes it; a one-line `KnotlogError` for a path DuckDB cannot
    open (its API takes UTF-8 text only, so a name with other bytes fails inside it
    with `std::bad_cast`)."""
    name = os.fspath(path)
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        raise KnotlogError(
            f"cannot open the index {printable(path)}: DuckDB takes only UTF-8 file names; "
            "rename it or give another --db"
        ) from None
    return name


DuckDBConfig = dict[str, str | bool | int | float | list[str]]


def require_index(db_path: Path) -> None:
    """The one-line `KnotlogError` of every command that reads an index (`--db`) when
    there is none at `db_path`."""
    if not db_path.is_file():
        raise KnotlogError(
            f"no index at {located(db_path)}; make one with `knotlog index`, or name "
            "another with --db FILE"
        )


def connect(
    path: Path,
    *,
    read_only: bool = False,
    config: DuckDBConfig | None = None,
    shown: Path | None = None,
) -> duckdb.DuckDBPyConnection:
    """DuckDB's connection to the index at `path`; one-line `KnotlogError`s for a path it
    cannot take, an index another process holds, or any other failure to open, naming
    `shown` (default `path`: another name for a temporary file)."""
    shown = path if shown is None else shown
    try:
        return duckdb.connect(database_name(path), read_only=read_only, config=config or {})
    except duckdb.IOException as e:
        if "lock" in str(e).lower():
            holder = "being written by" if read_only else "in use by"
            raise KnotlogError(
                f"the index {printable(shown)} is {holder} another process; "
                "try again when it finishes"
            ) from e
        raise KnotlogError(f"cannot open the index {printable(shown)}: {flattened(e)}") from e
    except duckdb.Error as e:
        raise KnotlogError(f"cannot open the index {printable(shown)}: {flattened(e)}") from e


@contextlib.contextmanager
def transaction(con: duckdb.DuckDBPyConnection) -> Iterator[None]:
    """`with transaction(con): ...` commits the block's statements, or rolls them back
    when the block raises. A COMMIT that fails (a full disk) has ended the transaction
    itself, so its error is what propagates, not the ROLLBACK's."""
    con.execute("BEGIN TRANSACTION")
    try:
        yield
        con.execute("COMMIT")
    except BaseException:
        with contextlib.suppress(duckdb.Error):
            con.execute("ROLLBACK")
        raise


INCOMING = "incoming_rows"  # the name `replace_rows` gives the new rows in its statements


@dataclass(frozen=True)
class Replacement:
    """The rows of one table `replace_rows` replaces.

    Parameters
    ----------
    table
        The table's name (knotlog's own; never user text).
    rows
        The new rows: an Arrow table whose columns are the table's first columns, in
        order (later ones take their defaults).
    delete_where
        An SQL condition on `table`'s rows, with `?` for `parameters`; it may name the
        new rows as `incoming_rows`.
    parameters
        The values of the condition's `?`s.
    """

    table: str
    rows: pa.Table
    delete_where: str
    parameters: Sequence[object] = ()


def replace_rows(
    con: duckdb.DuckDBPyConnection,
    table: str,
    rows: pa.Table,
    *,
    delete_where: str,
    parameters: Sequence[object] = (),
) -> None:
    """Replace rows of `table` in one transaction: delete those `delete_where` selects,
    then insert `rows` (see `Replacement`); `con` an open, writable connection."""
    replace_tables(con, [Replacement(table, rows, delete_where, parameters)])


def replace_tables(
    con: duckdb.DuckDBPyConnection,
    replacements: Sequence[Replacement],
    *,
    then: Sequence[str] = (),
) -> None:
    """Each of `replacements` in turn, then the statements `then`, all in one transaction:
    every table changes, or none does."""
    with transaction(con):
        for r in replacements:
            columns = ", ".join(r.rows.column_names)
            con.register(INCOMING, r.rows)
            try:
                con.execute(f"DELETE FROM {r.table} WHERE {r.delete_where}", list(r.parameters))
                con.execute(f"INSERT INTO {r.table} ({columns}) SELECT * FROM {INCOMING}")
            finally:
                con.unregister(INCOMING)
        for statement in then:
            con.execute(statement)


def write_failed(path: Path, error: duckdb.Error) -> KnotlogError:
    """The one-line error of a write to the index at `path` that DuckDB refused."""
    return KnotlogError(f"cannot write to the index {printable(path)}: {flattened(error)}")
