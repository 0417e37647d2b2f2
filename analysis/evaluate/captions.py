"""Numbered captions for the report's tables and figures: Table 1, Table 2, ... and
Figure 1, ... in the order they appear. One `Captions` numbers one report."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Captions:
    """The tables and figures numbered so far in one report."""

    tables: int = 0
    figures: int = 0

    def table(self, text: str) -> list[str]:
        """The caption line (and its blank line) that goes above the next table."""
        self.tables += 1
        return [f"**Table {self.tables}.** {text}", ""]

    def figure(self, file: str, text: str) -> list[str]:
        """The next figure, `file` beside the report, with its caption below it."""
        self.figures += 1
        return [f"![Figure {self.figures}]({file})", "", f"**Figure {self.figures}.** {text}", ""]
