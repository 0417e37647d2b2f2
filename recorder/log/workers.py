"""Worker processes for `knotlog record`: each records whole episodes, one at a time,
by index; the main process decides which (`Schedule`, `dispatch`) and collects their events.

Workers are spawned (not forked), so each builds its own pybullet world from nothing.
They ignore SIGINT: Ctrl-C reaches the main process, which terminates them. An episode
a worker was writing when terminated is left as a `.partial`, never under its final name.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import pickle
import queue
import signal
from dataclasses import dataclass, field
from multiprocessing.process import BaseProcess
from multiprocessing.queues import Queue, SimpleQueue
from typing import TYPE_CHECKING, Any

from knotlog.core.errors import KnotlogError
from knotlog.recorder.log.dispatch import DoneEvent, StepEvent

if TYPE_CHECKING:
    from knotlog.recorder.log.recording import RecordConfig
    from knotlog.recorder.records import StepResult

STEP, DONE, FAILED = "step", "done", "failed"
POLL_S = 0.25
JOIN_TIMEOUT_S = 10.0


def _work(
    pickled_config: bytes, worker_id: int, tasks: SimpleQueue[Any], events: Queue[Any]
) -> None:
    """A worker's main: record the episode of each index received, until None.

    The config comes pickled so that unpickling it (which imports the simulator) happens
    inside `simulator_import`, which hides pybullet's banner."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from knotlog.recorder.simulator_import import simulator_import

    try:
        with simulator_import():
            from knotlog.recorder.log.recording import record_episode

            config: RecordConfig = pickle.loads(pickled_config)
    except KnotlogError as e:
        events.put((FAILED, worker_id, None, str(e)))
        return
    while (index := tasks.get()) is not None:

        def on_step(result: StepResult, index: int = index) -> None:
            events.put((STEP, worker_id, index, result))

        try:
            done = record_episode(config, index, on_step=on_step)
        except Exception as e:
            events.put((FAILED, worker_id, index, f"{type(e).__name__}: {e}"))
            return
        events.put((DONE, worker_id, index, done))


@dataclass
class _Worker:
    process: BaseProcess
    tasks: SimpleQueue[Any]
    index: int | None = None  # the episode it is recording


@dataclass
class Pool:
    """Up to `size` workers, started as work appears; a context manager that stops them."""

    config: RecordConfig
    size: int
    context: Any = field(default_factory=lambda: mp.get_context("spawn"))
    workers: list[_Worker] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.events: Queue[Any] = self.context.Queue()

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def idle(self) -> _Worker | None:
        for worker in self.workers:
            if worker.index is None:
                return worker
        if len(self.workers) >= self.size:
            return None
        tasks: SimpleQueue[Any] = self.context.SimpleQueue()
        process = self.context.Process(
            target=_work,
            args=(pickle.dumps(self.config), len(self.workers), tasks, self.events),
            name=f"knotlog-record-{len(self.workers)}",
            daemon=True,
        )
        process.start()
        self.workers.append(_Worker(process, tasks))
        return self.workers[-1]

    def has_room(self) -> bool:
        return len(self.workers) < self.size or any(w.index is None for w in self.workers)

    def start(self, index: int) -> None:
        worker = self.idle()
        assert worker is not None
        worker.index = index
        worker.tasks.put(index)

    def busy(self) -> list[_Worker]:
        return [w for w in self.workers if w.index is not None]

    def running(self) -> bool:
        return bool(self.busy())

    def event(self) -> StepEvent | DoneEvent | None:
        """The next event, or None after POLL_S; raises if a worker failed or died."""
        try:
            kind, worker_id, index, payload = self.events.get(timeout=POLL_S)
        except queue.Empty:
            for worker in self.busy():
                code = worker.process.exitcode
                if code is not None:
                    raise KnotlogError(
                        f"the worker recording episode index {worker.index} died (exit code {code})"
                    ) from None
            return None
        if kind == FAILED:
            what = "a worker" if index is None else f"episode index {index}"
            raise KnotlogError(f"{what} failed: {payload}")
        if kind == STEP:
            return StepEvent(index, payload)
        self.workers[worker_id].index = None
        return DoneEvent(payload)

    def stop(self) -> None:
        """Terminate busy workers, let idle ones exit, and wait for all of them."""
        for worker in self.workers:
            if worker.index is not None:
                worker.process.terminate()
            elif worker.process.is_alive():
                with contextlib.suppress(OSError):
                    worker.tasks.put(None)
        for worker in self.workers:
            worker.process.join(JOIN_TIMEOUT_S)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
        self.workers.clear()
        self.events.close()
        self.events.cancel_join_thread()
