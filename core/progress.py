"""Progress bars on stderr, and the `--progress` option that controls them.

A bar is drawn only when stderr is a terminal, or when forced. It never writes to
stdout: when stdout shares stderr's terminal, lines printed to `sys.stdout` while a bar
is up are routed above it; when stdout is a pipe or a file it is left untouched.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from types import TracebackType
from typing import Literal, TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TaskID,
    TextColumn,
)

ProgressMode = Literal["auto", "always", "never"]
PROGRESS_MODES: tuple[ProgressMode, ...] = ("auto", "always", "never")


def add_progress_argument(parser: argparse.ArgumentParser) -> None:
    """The `--progress auto|always|never` option shared by the recording commands."""
    parser.add_argument(
        "--progress",
        choices=PROGRESS_MODES,
        default="auto",
        help="progress bar on stderr; auto: only when stderr is a terminal (default: auto)",
    )


def is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def same_terminal(a: TextIO, b: TextIO) -> bool:
    try:
        return (
            is_terminal(a)
            and is_terminal(b)
            and os.path.samestat(os.fstat(a.fileno()), os.fstat(b.fileno()))
        )
    except (AttributeError, OSError, ValueError):
        return False


def transient_bar(
    mode: ProgressMode, *columns: str | ProgressColumn, redirect_stdout: bool = False
) -> Progress | None:
    """A started bar on stderr that disappears when stopped, or None when `mode` shows
    none (auto: only when stderr is a terminal). Lines written to stderr while it shows,
    and to stdout with `redirect_stdout`, are printed above it."""
    forced = mode == "always"
    if not (forced or (mode == "auto" and is_terminal(sys.stderr))):
        return None
    progress = Progress(
        *columns,
        console=Console(file=sys.stderr, force_terminal=True if forced else None),
        transient=True,
        redirect_stdout=redirect_stdout,
        redirect_stderr=True,
    )
    progress.start()
    return progress


class CountProgress:
    """A bar of items done and items/s on stderr, for `index` (files) and `features`
    (steps); lines written to stderr while it shows are printed above it."""

    def __init__(self, total: int, *, label: str, unit: str, mode: ProgressMode = "auto") -> None:
        self.total, self.done, self.label, self.unit = total, 0, label, unit
        self._started = time.perf_counter()
        self._mode = mode
        self._progress: Progress | None = None
        self._task: TaskID | None = None

    def __enter__(self) -> CountProgress:
        self._progress = transient_bar(
            self._mode,
            TextColumn(self.label),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn(self.unit + " · {task.fields[rate]}"),
        )
        if self._progress is not None:
            self._task = self._progress.add_task("", total=self.total, rate=self.rate())
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    @property
    def elapsed_s(self) -> float:
        return max(time.perf_counter() - self._started, 1e-9)

    def rate(self) -> str:
        return f"{self.done / self.elapsed_s:.1f} {self.unit}/s"

    def advance(self, n: int = 1) -> None:
        self.done += n
        if self._progress is not None and self._task is not None:
            self._progress.update(self._task, completed=self.done, rate=self.rate())
