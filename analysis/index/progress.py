"""The `knotlog index` progress bar: files done, files/s, on stderr when it is a terminal.

Lines written to `sys.stderr` while it shows (warnings) are printed above it.
"""

from __future__ import annotations

import sys
import time
from types import TracebackType

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn

from recorder.progress import ProgressMode


class FileProgress:
    def __init__(self, total: int, *, mode: ProgressMode = "auto") -> None:
        self.total, self.done = total, 0
        self._started = time.perf_counter()
        self._forced = mode == "always"
        self._enabled = self._forced or (mode == "auto" and sys.stderr.isatty())
        self._progress: Progress | None = None
        self._task: TaskID | None = None

    def __enter__(self) -> FileProgress:
        if self._enabled:
            self._progress = Progress(
                TextColumn("indexing"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("files · {task.fields[rate]}"),
                console=Console(file=sys.stderr, force_terminal=True if self._forced else None),
                transient=True,
                redirect_stderr=True,
                redirect_stdout=False,
            )
            self._progress.start()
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
        return f"{self.done / self.elapsed_s:.1f} files/s"

    def advance(self) -> None:
        self.done += 1
        if self._progress is not None and self._task is not None:
            self._progress.update(self._task, completed=self.done, rate=self.rate())
