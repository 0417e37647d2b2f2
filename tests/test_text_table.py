"""`knotlog.core.text_table.aligned`, which simulate, info and query print their tables with."""

from __future__ import annotations

from knotlog.core.text_table import aligned


def test_columns_are_as_wide_as_their_widest_cell_and_numbers_align_right() -> None:
    lines = aligned([["name", "n"], ["a", "10"], ["longer", "2"]], right=[1])
    assert lines == ["name     n", "a       10", "longer   2"]


def test_the_header_rule_is_as_wide_as_each_column() -> None:
    assert aligned([["a", "bb"], ["ccc", "d"]], header_rule=True)[1] == "---  --"


def test_a_row_printed_alone_keeps_the_header_widths_unless_a_cell_is_longer() -> None:
    assert aligned([["1", "x"]], min_widths=[3, 3]) == ["1    x"]
    assert aligned([["12345", "x"]], min_widths=[3, 3]) == ["12345  x"]


def test_no_line_ends_in_spaces_and_indent_prefixes_every_line() -> None:
    lines = aligned([["a", ""], ["b", "c"]], indent=2, header_rule=True)
    assert lines == ["  a", "  -  -", "  b  c"]
    assert aligned([]) == []
