"""The table a benchmark prints: one row per figure, with its quantity, value and a note."""

from __future__ import annotations

from rich.table import Table


def figures(title: str, *, value: str = "value") -> Table:
    """An empty rich table titled `title`, its columns quantity, `value` (right-aligned)
    and note."""
    table = Table(title=title)
    table.add_column("quantity")
    table.add_column(value, justify="right")
    table.add_column("note")
    return table
