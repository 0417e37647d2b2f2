"""Bookkeeping for loops over episode steps (`simulate`, `record`): a running tally, the
closing summary, and a transient progress bar on stderr (see `knotlog.core.progress`).
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from types import TracebackType
from typing import TYPE_CHECKING

from rich.progress import BarColumn, Progress, TaskID, TextColumn

from knotlog.core.progress import ProgressMode, same_terminal, transient_bar
from knotlog.schemas.labels import LABEL_FAILURE

if TYPE_CHECKING:
    from knotlog.recorder.records import StepResult


@dataclass
class StepTally:
    """What a loop has produced so far."""

    steps: int = 0
    episodes: int = 0  # finished episodes
    failures: int = 0
    labels: Counter[str] = field(default_factory=Counter)
    # Seeds of episodes whose latest step left the overhand knot (one that a later step
    # lost is not counted: the same as the index's `knot_tied`).
    knotted: set[int] = field(default_factory=set)
    started: float = field(default_factory=time.perf_counter)
    resumed_steps: int = 0  # of `steps`, those found on disk (`--resume`): not in the rate

    def add(self, result: StepResult) -> None:
        self.steps += 1
        self.failures += result.label == LABEL_FAILURE
        self.labels[result.label] += 1
        if result.overhand:
            self.knotted.add(result.episode)
        else:
            self.knotted.discard(result.episode)

    @property
    def elapsed_s(self) -> float:
        return max(time.perf_counter() - self.started, 1e-9)

    @property
    def steps_per_s(self) -> float:
        return (self.steps - self.resumed_steps) / self.elapsed_s

    def failure_rate(self) -> str:
        return _percent(self.failures, self.steps)

    def summary_lines(self) -> list[str]:
        lines = [
            f"steps         {self.steps}",
            f"episodes      {self.episodes}",
            "classes",
        ]
        order = sorted(self.labels, key=lambda label: (label == LABEL_FAILURE, label))
        width = max((len(label) for label in order), default=0)
        for label in order:
            count = self.labels[label]
            lines.append(f"  {label:<{width}}  {count:>6}  {_percent(count, self.steps):>6}")
        lines += [
            f"failure rate  {self.failure_rate()}",
            f"knots tied    {len(self.knotted)}",
            f"steps/s       {self.steps_per_s:.2f}",
        ]
        if self.resumed_steps:
            recorded = self.steps - self.resumed_steps
            lines[-1] += f" ({recorded} steps recorded now, {self.resumed_steps} resumed)"
        return lines


def _percent(part: int, whole: int) -> str:
    return f"{part / whole:.1%}" if whole else "-"


class StepProgress:
    """Shows a tally: steps done, steps/s, episodes done, failure rate so far, then the
    time elapsed and left. The bar counts towards `total_steps`; when only
    `total_episodes` is given it counts episodes, a running episode filling its share
    step by step, as a fraction of `max_steps` (it may end sooner: its share then fills
    at once), so that one long episode does not leave the bar empty.

    A context manager; call `step` for each step and `episode_done` for each finished
    episode. Disabled, it only keeps the tally.
    """

    def __init__(
        self,
        tally: StepTally,
        *,
        total_steps: int | None = None,
        total_episodes: int | None = None,
        max_steps: int = 1,
        mode: ProgressMode = "auto",
        description: str = "simulating",
    ) -> None:
        self.tally, self.total_episodes = tally, total_episodes
        self._total_steps, self._description = total_steps, description
        self._max_steps, self._mode = max_steps, mode
        self._by_episodes = total_steps is None and total_episodes is not None
        self._running: Counter[int] = Counter()  # episode seed -> its steps so far
        self._progress: Progress | None = None
        self._task: TaskID | None = None

    def __enter__(self) -> StepProgress:
        self._progress = transient_bar(
            self._mode,
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[count]}"),
            TextColumn("{task.fields[detail]}"),
            redirect_stdout=same_terminal(sys.stdout, sys.stderr),
        )
        if self._progress is None:
            return self
        total = self.total_episodes if self._by_episodes else self._total_steps
        self._task = self._progress.add_task(self._description, total=total, count="", detail="")
        self._refresh()  # from where a resumed recording stands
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

    def step(self, result: StepResult) -> None:
        """One more step of the episode `result.episode` (a seed)."""
        self.tally.add(result)
        self._running[result.episode] += 1
        self._refresh()

    def episode_done(self, seed: int) -> None:
        self.tally.episodes += 1
        self._running.pop(seed, None)
        self._refresh()

    @property
    def position(self) -> float:
        """Where the bar stands: steps, or episodes with the running ones' shares."""
        if not self._by_episodes:
            return self.tally.steps
        running = sum(min(n, self._max_steps) for n in self._running.values())
        return self.tally.episodes + running / self._max_steps

    def _fields(self) -> tuple[str, str]:
        """The bar's count (`3/10`) and what follows it: the other quantities, formatted."""
        tally = self.tally
        if self._by_episodes:
            count = f"{tally.episodes}/{self.total_episodes}"
            parts = [f"episodes · {tally.steps} steps"]
        else:
            count = f"{tally.steps}/{self._total_steps}"
            parts = [f"steps · {tally.episodes} episodes"]
        parts += [f"{tally.steps_per_s:.2f} steps/s", f"failure rate {tally.failure_rate()}"]
        return count, " · ".join(parts)

    def _refresh(self) -> None:
        if self._progress is not None and self._task is not None:
            count, detail = self._fields()
            self._progress.update(self._task, completed=self.position, count=count, detail=detail)
