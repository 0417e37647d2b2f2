"""`knotlog query`: SQL over the index, on a read-only connection, printed as a table,
CSV or JSON.

Only statements that read are run (SELECT and friends, EXPLAIN, PRAGMA, CALL); anything
else is refused before it reaches DuckDB, and the connection is read-only besides. Every
failure is one line: the index missing or being written by another process
(`QueryError`, exit status 1), a SQL error or a refused statement (`SqlError`, exit 2).
"""

from __future__ import annotations

import csv
import datetime
import decimal
import json
import math
import sys
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import duckdb

from recorder.exceptions import KnotlogError

READ_STATEMENTS = frozenset({"SELECT", "EXPLAIN", "PRAGMA", "CALL"})
FORMATS = ("table", "csv", "json")


class SqlError(KnotlogError):
    """The statement failed or was refused (exit status 2)."""


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def connect(db_path: Path) -> duckdb.DuckDBPyConnection:
    if not db_path.is_file():
        raise KnotlogError(f"no index at {db_path}; make one with `knotlog index`")
    try:
        return duckdb.connect(str(db_path), read_only=True)
    except duckdb.IOException as e:
        if "lock" in str(e).lower():
            raise KnotlogError(
                f"the index {db_path} is being written by another process; "
                "try again when it finishes"
            ) from e
        raise KnotlogError(f"cannot open the index {db_path}: {_one_line(e)}") from e
    except duckdb.Error as e:
        raise KnotlogError(f"cannot open the index {db_path}: {_one_line(e)}") from e


def run(con: duckdb.DuckDBPyConnection, sql: str) -> tuple[list[str], list[tuple[Any, ...]]]:
    """Column names and rows of the last statement of `sql`."""
    try:
        statements = con.extract_statements(sql)
    except duckdb.Error as e:
        raise SqlError(_one_line(e)) from e
    if not statements:
        raise SqlError("no SQL statement given")
    for statement in statements:
        kind = statement.type.name
        if kind not in READ_STATEMENTS:
            allowed = ", ".join(sorted(READ_STATEMENTS))
            raise SqlError(f"refused: {kind} statement; only {allowed} statements are run")
    try:
        for statement in statements[:-1]:
            con.execute(statement)
        cursor = con.execute(statements[-1])
        names = [d[0] for d in cursor.description or []]
        return names, cursor.fetchall() if names else []
    except duckdb.Error as e:
        if "read-only" in str(e):
            raise SqlError(f"refused: the index is read-only here ({_one_line(e)})") from e
        raise SqlError(_one_line(e)) from e


def _plain(value: Any) -> Any:
    """A JSON-friendly form of a DuckDB value."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, decimal.Decimal):
        return float(value)
    if isinstance(value, datetime.date | datetime.time | datetime.timedelta):
        return str(value) if isinstance(value, datetime.timedelta) else value.isoformat()
    if isinstance(value, uuid.UUID):
        return str(value)
    if isinstance(value, bytes | bytearray | memoryview):
        return bytes(value).hex()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _cell(value: Any) -> str:
    if value is None:
        return "NULL"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value) if not isinstance(value, list | dict) else json.dumps(_plain(value))


def write(
    names: Sequence[str], rows: Sequence[Sequence[Any]], fmt: str, out: TextIO | None = None
) -> None:
    out = sys.stdout if out is None else out
    if fmt == "json":
        records = [dict(zip(names, (_plain(v) for v in row), strict=True)) for row in rows]
        json.dump(records, out, indent=1)
        out.write("\n")
    elif fmt == "csv":
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(names)
        for row in rows:
            writer.writerow(["" if v is None else _cell(v) for v in row])
    else:
        cells = [[_cell(v) for v in row] for row in rows]
        widths = [max([len(n), *(len(r[i]) for r in cells)]) for i, n in enumerate(names)]
        numeric = [
            all(isinstance(row[i], int | float) and not isinstance(row[i], bool) for row in rows)
            and bool(rows)
            for i in range(len(names))
        ]

        def line(values: Sequence[str]) -> str:
            parts = (
                f"{v:>{w}}" if num else f"{v:<{w}}"
                for v, w, num in zip(values, widths, numeric, strict=True)
            )
            return "  ".join(parts).rstrip()

        out.write(line(names) + "\n")
        out.write("  ".join("-" * w for w in widths) + "\n")
        for row_cells in cells:
            out.write(line(row_cells) + "\n")
        out.write(f"({len(rows)} row{'' if len(rows) == 1 else 's'})\n")
