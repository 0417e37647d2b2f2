"""The one way the index is opened for SQL a user wrote (`knotlog query`, `review --where`):
a read-only DuckDB connection that can change nothing, and DuckDB's own parser deciding
which statements run.

The connection (`connect`) is `read_only=True` and, from its first statement on, has
`enable_external_access = false` (no file outside the index is read or written, so no COPY,
ATTACH, IMPORT or EXPORT DATABASE, no extension installed), no extension auto-installed or
auto-loaded, no community extension, no persistent secret and no scan of Python variables;
then `lock_configuration = true`, so no statement can change a setting back. With
`allow_files=True` (`knotlog query --allow-files`) external access stays on, so `read_csv`,
`read_parquet`, `read_json`, `glob`, ... read local files; nothing writes even then, because
the statements that write (COPY, EXPORT, IMPORT, ATTACH, INSTALL, ...) never pass `check`.

`check` runs on each statement of DuckDB's own parse (`extract_statements`): SELECT (with
FROM-first, WITH, VALUES, SHOW, DESCRIBE, SUMMARIZE), CALL of a table function, EXPLAIN or
EXPLAIN ANALYZE of one SELECT (EXPLAIN ANALYZE runs what it explains), and the PRAGMAs of
`READ_PRAGMAS`. Everything else is refused with `SqlError` (exit status 2), IMPORT DATABASE
and COPY FROM DATABASE among them (DuckDB classifies both as PRAGMA statements).
"""

from __future__ import annotations

from pathlib import Path

import duckdb

from knotlog.analysis.index import database
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import one_line

# PRAGMAs that only read: the index's tables, their columns and storage, the database's size,
# and facts about DuckDB itself. Any other PRAGMA (settings, profiling, checkpoints, ...) is
# refused even though the locked configuration would stop most of them.
READ_PRAGMAS = frozenset(
    {
        "collations",
        "database_list",
        "database_size",
        "functions",
        "metadata_info",
        "platform",
        "show_databases",
        "show_tables",
        "show_tables_expanded",
        "storage_info",
        "table_info",
        "version",
    }
)
ALLOWED = (
    "only SELECT, CALL, EXPLAIN [ANALYZE] of a SELECT and the PRAGMAs "
    + ", ".join(sorted(READ_PRAGMAS))
    + " are run"
)
_LOCKED_DOWN = {
    "autoinstall_known_extensions": False,
    "autoload_known_extensions": False,
    "allow_community_extensions": False,
    "allow_persistent_secrets": False,
    "python_enable_replacements": False,
}


class SqlError(KnotlogError):
    """The statement failed or was refused (exit status 2)."""


def connect(db_path: Path, *, allow_files: bool = False) -> duckdb.DuckDBPyConnection:
    """The index at `db_path`, read-only and locked down as the module says; one-line
    `KnotlogError`s for a missing index or one being written by another process."""
    database.require_index(db_path)
    # Given at connect time, so they hold from the first statement; the lock comes after.
    config: database.DuckDBConfig = {**_LOCKED_DOWN, "enable_external_access": allow_files}
    con = database.connect(db_path, read_only=True, config=config)
    con.execute("SET lock_configuration = true")  # last: from here on no setting changes
    return con


def _words(text: str) -> list[tuple[int, str]]:
    """(offset, text) of each token of `text` but comments, by DuckDB's tokenizer."""
    tokens = duckdb.tokenize(text)
    ends = [offset for offset, _ in tokens[1:]] + [len(text)]
    return [
        (offset, text[offset:end].strip())
        for (offset, kind), end in zip(tokens, ends, strict=True)
        if kind != duckdb.token_type.comment
    ]


def _head(words: list[tuple[int, str]]) -> str:
    return " ".join(w for _, w in words[:2]).upper()


def _explained(con: duckdb.DuckDBPyConnection, text: str, words: list[tuple[int, str]]) -> str:
    """The kind of statement an EXPLAIN statement explains, parsed by DuckDB."""
    i = 1
    if i < len(words) and words[i][1].upper() in ("ANALYZE", "ANALYSE"):
        i += 1
    if i < len(words) and words[i][1] == "(":  # options: EXPLAIN (FORMAT json) ...
        depth = 0
        while i < len(words):
            depth += {"(": 1, ")": -1}.get(words[i][1], 0)
            i += 1
            if depth == 0:
                break
    if i >= len(words):
        return "nothing"
    try:
        inner = con.extract_statements(text[words[i][0] :])
        kinds = [statement.type.name for statement in inner]
    except (duckdb.Error, ValueError):
        return _head(words[i:])
    return kinds[0] if len(kinds) == 1 else f"{len(kinds)} statements"


def check(con: duckdb.DuckDBPyConnection, statement: duckdb.Statement) -> None:
    """Refuse `statement` (one of `con.extract_statements(...)`) unless it only reads."""
    text = statement.query
    words = _words(text)
    try:
        kind = statement.type.name
    except ValueError:  # a statement type this duckdb module has no name for
        raise SqlError(f"refused: {_head(words)}; {ALLOWED}") from None
    if kind in ("SELECT", "CALL"):
        return
    if kind == "EXPLAIN":
        explained = _explained(con, text, words)
        if explained != "SELECT":
            raise SqlError(f"refused: EXPLAIN of {explained}; {ALLOWED}")
        return
    if kind == "PRAGMA":
        is_pragma = len(words) >= 2 and words[0][1].upper() == "PRAGMA"
        plain_call = len(words) == 2 or (len(words) > 2 and words[2][1] in ("(", ";"))
        if is_pragma and words[1][1].lower() in READ_PRAGMAS and plain_call:
            return
        what = f"PRAGMA {words[1][1]}" if is_pragma else _head(words)
        raise SqlError(f"refused: {what}; {ALLOWED}")
    first = words[0][1].upper() if words else kind
    what = f"{kind} statement" if first == kind else f"{first} (a {kind} statement)"
    raise SqlError(f"refused: {what}; {ALLOWED}")


def statements(con: duckdb.DuckDBPyConnection, sql: str) -> list[duckdb.Statement]:
    """DuckDB's parse of `sql`, each statement checked; `SqlError` for a syntax error, for
    no statement at all, or for the first statement that may not run."""
    try:
        parsed = con.extract_statements(sql)
    except duckdb.Error as e:
        raise SqlError(one_line(e)) from e
    if not parsed:
        raise SqlError("no SQL statement given")
    for statement in parsed:
        check(con, statement)
    return parsed


def sql_error(error: duckdb.Error, *, files_hint: str = "") -> SqlError:
    """The one-line `SqlError` for a DuckDB error met while running checked statements;
    what the locked connection stopped reads `refused: ...`."""
    message = one_line(error)
    if isinstance(error, duckdb.PermissionException):
        return SqlError(f"refused: {message}{files_hint}")
    if "read-only" in message:
        return SqlError(f"refused: the index is read-only here ({message})")
    if "configuration has been locked" in message:
        return SqlError(f"refused: settings are locked here ({message})")
    return SqlError(message)
