"""Plain-text tables for a terminal: each column as wide as its widest cell, two spaces
between columns, no trailing spaces (`knotlog simulate`, `info` and `query` print them)."""

from __future__ import annotations

from collections.abc import Collection, Sequence


def aligned(
    rows: Sequence[Sequence[str]],
    *,
    right: Collection[int] = (),
    min_widths: Sequence[int] | None = None,
    indent: int = 0,
    header_rule: bool = False,
) -> list[str]:
    """The rows as lines of aligned cells.

    Parameters
    ----------
    rows
        The cells, already text, the same number in every row.
    right
        The columns aligned right (numbers); the others are aligned left.
    min_widths
        Each column's least width (a table printed a row at a time keeps its columns
        where the header put them; a longer cell widens only its own row).
    indent
        Spaces before every line.
    header_rule
        A line of dashes under the first row, as wide as each column.
    """
    if not rows:
        return []
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    if min_widths is not None:
        widths = [max(w, m) for w, m in zip(widths, min_widths, strict=True)]
    lines = [
        " " * indent
        + "  ".join(
            cell.rjust(width) if i in right else cell.ljust(width)
            for i, (cell, width) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in rows
    ]
    if header_rule:
        lines.insert(1, " " * indent + "  ".join("-" * w for w in widths))
    return lines
