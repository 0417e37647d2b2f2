"""What the index holds, one line per table and view, as `knotlog query --help` lists it:
the indexer's tables (`index.tables`), the tables other commands add to it (`features`,
`evaluations`, `oof_predictions`, `predictions`, from the DDL those commands run) and the
views (`index.views`, those `knotlog evaluate` makes included). Names come from the
definitions, so the list cannot drift from them.

Imported only when that help is shown: the modules that define the tables load DuckDB,
Arrow and scikit-learn.
"""

from __future__ import annotations

import re
import shutil
import textwrap
from dataclasses import dataclass

_CREATED = re.compile(r"CREATE TABLE IF NOT EXISTS (\w+) ")


@dataclass(frozen=True)
class Entry:
    """A table or view of the index: its name and what a row is, in one line."""

    name: str
    about: str


def table_name(ddl: str) -> str:
    """The table a `CREATE TABLE IF NOT EXISTS` statement makes."""
    found = _CREATED.match(ddl)
    if found is None:
        raise ValueError(f"not a CREATE TABLE IF NOT EXISTS statement: {ddl[:60]!r}")
    return found.group(1)


def command_tables() -> dict[str, str]:
    """The DDL of each table a command other than `index` adds, with what a row is."""
    from knotlog.analysis.evaluate.table import DDL as EVALUATIONS_DDL
    from knotlog.analysis.evaluate.table import OOF_DDL
    from knotlog.analysis.features.vectors import FEATURES_DDL
    from knotlog.analysis.model.prediction import PREDICTIONS_DDL

    return {
        FEATURES_DDL: "one row per step and feature kind (knotlog features): the kind's "
        "parameters and the vector, sparse or dense (dense_vector(...) expands it)",
        EVALUATIONS_DDL: "one row per reported number (knotlog evaluate): dataset and "
        "settings hashes, section, feature set, error and interval",
        OOF_DDL: "one row per step, feature set and outer repeat of the nested "
        "cross-validation (knotlog evaluate): the out-of-fold predicted label, whether it "
        "is correct, its confidence and p_failure",
        PREDICTIONS_DDL: "one row per step and model (knotlog predict --db): the predicted "
        "label and its confidence",
    }


def tables() -> list[Entry]:
    """Every table of an index, in the order `knotlog query --help` lists them."""
    from knotlog.analysis.index import tables as index_tables

    indexed = (
        index_tables.EPISODES,
        *(t for t in index_tables.ALL_TABLES if t is not index_tables.EPISODES),
    )
    return [
        *(Entry(t.name, t.about) for t in indexed),
        Entry(table_name(index_tables.INDEX_INFO_DDL), index_tables.INDEX_INFO_ABOUT),
        *(Entry(table_name(ddl), about) for ddl, about in command_tables().items()),
    ]


def views() -> list[Entry]:
    """Every view of an index."""
    from knotlog.analysis.index.views import EVALUATION_VIEWS, VIEWS

    return [Entry(name, view.about) for name, view in (VIEWS | EVALUATION_VIEWS).items()]


def listing(*, width: int | None = None) -> str:
    """The tables and views with one line each, and how to see more, wrapped to `width`
    (default: as argparse wraps, to the terminal's width less 2)."""
    width = width or shutil.get_terminal_size().columns - 2
    entries = {"tables": tables(), "views": views()}
    column = 4 + max(len(e.name) for group in entries.values() for e in group) + 2
    lines = textwrap.wrap(
        "what the index holds, each table and view in one line; "
        'knotlog query "SHOW ALL TABLES" lists them with their columns, '
        'knotlog query "DESCRIBE steps" the columns of one with their types, and '
        "docs/index.md describes every column:",
        width,
    )
    for heading, group in entries.items():
        lines.append(f"  {heading}")
        for entry in group:
            lines += textwrap.wrap(
                entry.about,
                width,
                initial_indent=f"    {entry.name}".ljust(column),
                subsequent_indent=" " * column,
            )
    return "\n".join(lines)
