"""Progress bars on stderr, and the `--progress` option that controls them.

A bar is drawn only when stderr is a terminal, or when forced. Every bar ends with the
time elapsed and the time left (estimated from the recent rate; `?` until there is one),
and a `Status` shows a spinner with the time elapsed while a command prepares work it
cannot count yet. Neither writes to stdout: when stdout shares stderr's terminal, lines
printed to `sys.stdout` while a bar is up are routed above it; when stdout is a pipe or a
file it is left untouched.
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
    SpinnerColumn,
    Task,
    TaskID,
    TextColumn,
)
from rich.text import Text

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


def clock(seconds: float) -> str:
    """A duration as a clock reads: `m:ss`, or `h:mm:ss` from an hour on."""
    minutes, secs = divmod(int(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02}:{secs:02}" if hours else f"{minutes}:{secs:02}"


class TimeColumn(ProgressColumn):
    """`· 0:12 elapsed · 1:05 left`: the left time from rich's estimate of the recent
    rate, `?` until there is one; no left time for a task without a total."""

    def render(self, task: Task) -> Text:
        text = f"· {clock(task.elapsed or 0.0)} elapsed"
        if task.total is not None:
            left = task.time_remaining
            text += f" · {'?' if left is None else clock(left)} left"
        return Text(text)


def transient_bar(
    mode: ProgressMode, *columns: str | ProgressColumn, redirect_stdout: bool = False
) -> Progress | None:
    """A started bar on stderr that disappears when stopped, or None when `mode` shows
    none (auto: only when stderr is a terminal); `columns`, then the time elapsed and
    left. Lines written to stderr while it shows, and to stdout with `redirect_stdout`,
    are printed above it."""
    forced = mode == "always"
    if not (forced or (mode == "auto" and is_terminal(sys.stderr))):
        return None
    progress = Progress(
        *columns,
        TimeColumn(),
        console=Console(file=sys.stderr, force_terminal=True if forced else None),
        transient=True,
        redirect_stdout=redirect_stdout,
        redirect_stderr=True,
    )
    progress.start()
    return progress


class Status:
    """A spinner, a text and the time elapsed on stderr while a command prepares work it
    cannot count yet (nothing when `mode` shows no bar). A context manager; `stop` ends
    it sooner, before the command's bar starts (one display at a time)."""

    def __init__(self, mode: ProgressMode, text: str) -> None:
        self._mode, self._text = mode, text
        self._progress: Progress | None = None

    def __enter__(self) -> Status:
        self._progress = transient_bar(self._mode, SpinnerColumn(), TextColumn(self._text))
        if self._progress is not None:
            self._progress.add_task("", total=None)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None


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
