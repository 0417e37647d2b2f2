"""The tables the docs hold that the code defines: docs/log-format.md's topics, metadata
keys and schema version against knotlog.schemas.topics, docs/index.md's tables,
columns and views against the index's DDL, so that neither can drift from the other."""

from __future__ import annotations

import re
from pathlib import Path

from knotlog_runner import REPO

from knotlog.analysis import catalog
from knotlog.analysis.index import store, views
from knotlog.schemas import SCHEMA_VERSION, topics

DOCS = REPO / "docs"


def markdown_rows(text: str, columns: int) -> list[list[str]]:
    """The cells of every table row of `columns` cells whose first cell is `code`."""
    rows = []
    for line in text.splitlines():
        if re.match(r"\| `[^`]+` \|", line):
            cells = [cell.strip() for cell in line.strip().strip("|").split(" | ")]
            if len(cells) == columns:
                rows.append(cells)
    return rows


def without_parentheses(text: str) -> str:
    """`text` less every (balanced) parenthesised part: what describes a column."""
    out, depth = [], 0
    for char in text:
        depth += char == "("
        if depth == 0:
            out.append(char)
        depth -= char == ")" and depth > 0
    return "".join(out)


def named_columns(cell: str) -> list[str]:
    return re.findall(r"`([^`]+)`", without_parentheses(cell))


def test_the_log_format_documents_every_topic_as_the_constants_module_says() -> None:
    rows = {}
    for name, schema, rate, frame in markdown_rows((DOCS / "log-format.md").read_text(), 4):
        rows[name.strip("`")] = (schema.strip("`"), rate, frame)
    assert set(rows) == {t.name for t in topics.TOPICS}
    for topic in topics.TOPICS:
        schema, rate, frame = rows[topic.name]
        assert schema == topic.schema
        assert rate.startswith(topic.rate), (topic.name, rate)
        assert frame == (f"`{topic.frame}`" if topic.frame != "-" else "-")


def test_the_log_format_names_every_metadata_key_the_constants_module_lists() -> None:
    text = (DOCS / "log-format.md").read_text()
    paragraph = text[text.index("**Metadata.**") :].split("\n\n")[0]
    named = set(re.findall(r"`([a-z_]+)`", paragraph))
    missing = [key for key in topics.METADATA_KEYS if key not in named]
    assert not missing, f"docs/log-format.md's metadata paragraph lacks {missing}"
    assert f"named `{topics.METADATA_NAME}`" in paragraph


def test_the_log_format_states_the_schema_version_the_code_writes() -> None:
    text = (DOCS / "log-format.md").read_text()
    assert re.findall(r"The schema version is \*\*(\d+)\*\*", text) == [str(SCHEMA_VERSION)]


def index_columns(tmp_path: Path) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """(table -> columns, view -> columns) of an index made by the indexer's own code,
    with the tables the features, evaluate and predict commands add and evaluate's views."""
    con = store.open_for_writing(tmp_path / "index.duckdb")
    try:
        for ddl in catalog.command_tables():
            con.execute(ddl)
        for statement in views.create_statements(views.EVALUATION_VIEWS):
            con.execute(statement)  # as `knotlog evaluate` makes them, after its tables
        found: dict[str, dict[str, list[str]]] = {"BASE TABLE": {}, "VIEW": {}}
        for kind, table, column in con.execute(
            "SELECT t.table_type, c.table_name, c.column_name FROM information_schema.columns c "
            "JOIN information_schema.tables t USING (table_catalog, table_schema, table_name) "
            "ORDER BY c.table_name, c.ordinal_position"
        ).fetchall():
            found[kind].setdefault(table, []).append(column)
    finally:
        con.close()
    return found["BASE TABLE"], found["VIEW"]


def test_the_index_page_documents_every_table_and_view_with_its_columns_in_order(
    tmp_path: Path,
) -> None:
    tables, views = index_columns(tmp_path)
    text = (DOCS / "index.md").read_text()
    documented_tables = {
        name.strip("`"): named_columns(columns)
        for name, _, columns in markdown_rows(text.split("## Views")[0], 3)
    }
    documented_views = {
        name.strip("`"): named_columns(columns)
        for name, columns in markdown_rows(text.split("## Views")[1], 2)
    }
    assert documented_tables == tables
    assert documented_views == views
