"""Errors of the learning stage; each is reported as one line by the CLI."""

from __future__ import annotations

from knotlog.core.errors import KnotlogError


class DatasetError(KnotlogError):
    """The index cannot give the dataset asked for (no steps, features missing, ...)."""


class ClassesError(KnotlogError):
    def __init__(self, counts: dict[str, int]) -> None:
        self.counts = counts
        shown = ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"
        super().__init__(
            f"a classifier needs steps of at least two labels; the dataset has {shown}"
        )
