"""The loop of `knotlog record` that every kind of worker shares: start the episodes the
`Schedule` allows on a pool of workers, pass on what they report, and stop once the
recording is settled. The pools are local processes (`workers`) and Ray tasks
(`ray_workers`); either reports a step and a finished episode the same way.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import FrameType
from typing import TYPE_CHECKING, Protocol

from knotlog.recorder.log.schedule import Schedule

if TYPE_CHECKING:
    from knotlog.recorder.log.recording import EpisodeDone
    from knotlog.recorder.records import StepResult


@dataclass(frozen=True)
class StepEvent:
    """Episode `index` recorded one more step."""

    index: int
    result: StepResult


@dataclass(frozen=True)
class DoneEvent:
    """An episode is finished, its file under its final name in `--out`."""

    done: EpisodeDone


class EpisodePool(Protocol):
    """Workers that record episodes by index; a failed episode raises `KnotlogError`
    from `event`. A context manager: leaving it stops the episodes still running."""

    def __enter__(self) -> EpisodePool:
        """The pool itself."""

    def __exit__(self, *exc: object) -> None:
        """Stop what still runs; an interrupted episode leaves no file under its final name."""

    def has_room(self) -> bool:
        """Whether `start` may be called now."""

    def start(self, index: int) -> None:
        """Begin recording episode `index`."""

    def running(self) -> bool:
        """Whether any episode is being recorded."""

    def event(self) -> StepEvent | DoneEvent | None:
        """The next report, or None after a short wait without one."""


def record_scheduled(
    schedule: Schedule,
    pool: EpisodePool,
    *,
    on_step: Callable[[int, StepResult], None],
    on_done: Callable[[EpisodeDone], None],
) -> int:
    """Record episodes on `pool` until `schedule` settles; return its last index (-1 when
    empty), the pool stopped.

    Episodes started speculatively past that index are stopped; their files stay (the
    caller deletes them), as do the `.partial` files of any interrupted episode. SIGTERM
    meanwhile is Ctrl-C (KeyboardInterrupt)."""
    with _interrupt_on_sigterm(), pool:
        while (last := schedule.last_index()) is None:
            while pool.has_room() and (index := schedule.next_index()) is not None:
                pool.start(index)
            if not pool.running():
                raise RuntimeError("schedule is stuck: nothing running and nothing settled")
            event = pool.event()
            if isinstance(event, StepEvent):
                schedule.step(event.index)
                on_step(event.index, event.result)
            elif isinstance(event, DoneEvent):
                schedule.finish(event.done.index, event.done.steps)
                on_done(event.done)
        return last


@contextlib.contextmanager
def _interrupt_on_sigterm() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C while recording, so that it cleans up the same way."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
