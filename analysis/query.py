"""`knotlog query`: SQL over the index, on `readonly_sql`'s locked read-only connection,
printed as a table, CSV or JSON.

Only statements that read are run (`readonly_sql.check`: SELECT, CALL, EXPLAIN [ANALYZE] of a
SELECT, a few PRAGMAs); anything else is refused before it reaches DuckDB, and the
connection could not write or touch a file besides. Every failure is one line: the index
missing or being written by another process (`KnotlogError`, exit status 1), a SQL error or
a refused statement (`readonly_sql.SqlError`, exit 2).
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
from typing import Any, TextIO

import duckdb

from knotlog.analysis import readonly_sql
from knotlog.core.terminal import printable
from knotlog.core.text_table import aligned

FORMATS = ("table", "csv", "json")
FILES_HINT = "; `knotlog query --allow-files` reads files (and never writes them)"


def run(
    con: duckdb.DuckDBPyConnection, sql: str, *, files_hint: str = FILES_HINT
) -> tuple[list[str], list[tuple[Any, ...]]]:
    """Column names and rows of the last statement of `sql`, each statement checked by
    `readonly_sql.statements` first; `files_hint` ends a refusal to touch a file."""
    statements = readonly_sql.statements(con, sql)
    try:
        for statement in statements[:-1]:
            con.execute(statement)
        cursor = con.execute(statements[-1])
        names = [d[0] for d in cursor.description or []]
        return names, cursor.fetchall() if names else []
    except duckdb.Error as e:
        raise readonly_sql.sql_error(e, files_hint=files_hint) from e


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
    else:  # for a terminal: text from the files (names, messages) is escaped
        cells = [[printable(_cell(v)) for v in row] for row in rows]
        names = [printable(n) for n in names]
        numeric = [
            i
            for i in range(len(names))
            if rows
            and all(
                isinstance(row[i], int | float) and not isinstance(row[i], bool) for row in rows
            )
        ]
        for text in aligned([names, *cells], right=numeric, header_rule=True):
            out.write(text + "\n")
        out.write(f"({len(rows)} row{'' if len(rows) == 1 else 's'})\n")
