"""Ray tasks for `knotlog record --ray`: one task per episode, as many running as the
cluster has CPUs, scheduled by the same loop as the local workers (`dispatch`).

A task records its episode into a temporary folder of the worker it runs on (without
fsync: the file is not kept there) and returns the finished file's bytes with its step
results; the driver writes the bytes into `--out` as a local worker writes its file
(`.partial`, fsync, rename). So `--out` is the driver's alone, and a task whose worker or
node dies runs again elsewhere (`TASK_RETRIES`) to the same bytes. Steps are reported
when their episode's task returns.
"""

from __future__ import annotations

import pickle
import tempfile
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from knotlog.core.cluster import TASK_RETRIES, RaySession, task_error
from knotlog.core.errors import KnotlogError
from knotlog.recorder.log.dispatch import DoneEvent, StepEvent
from knotlog.recorder.log.recording import (
    EpisodeDone,
    RecordConfig,
    episode_header,
    episode_path,
    record_episode,
)
from knotlog.recorder.log.workers import JOIN_TIMEOUT_S, POLL_S
from knotlog.recorder.log.writer import write_finished

if TYPE_CHECKING:
    from knotlog.recorder.records import StepResult


@dataclass(frozen=True)
class RecordedEpisode:
    """What a task returns: the episode's summary, its steps' results and its file."""

    done: EpisodeDone
    results: list[StepResult]
    data: bytes


def _config(pickled_config: bytes) -> RecordConfig:
    """The config, unpickled (which imports the simulator) with pybullet's banner hidden."""
    from knotlog.recorder.simulator_import import simulator_import

    with simulator_import():
        config: RecordConfig = pickle.loads(pickled_config)
    return config


def record_on_worker(pickled_config: bytes, index: int) -> RecordedEpisode:
    """The task: record episode `index` into a temporary folder, return its file."""
    config = _config(pickled_config)
    results: list[StepResult] = []
    with tempfile.TemporaryDirectory(prefix="knotlog-record-") as folder:
        here = replace(config, out=Path(folder), fsync=False)
        done = record_episode(here, index, on_step=results.append)
        data = episode_path(here, done.seed).read_bytes()
    return RecordedEpisode(done, results, data)


def episode_metadata_on_worker(pickled_config: bytes) -> dict[str, str]:
    """The `episode` metadata a worker records (its platform, not the driver's)."""
    return episode_header(_config(pickled_config), 0).metadata()


def worker_metadata(session: RaySession, config: RecordConfig) -> dict[str, str]:
    """What a worker of the cluster writes in a file's `episode` metadata: `--resume`
    checks the files it finds against this (the driver may run on another machine)."""
    ray = session.ray
    task = ray.remote(num_cpus=0, max_retries=TASK_RETRIES)(episode_metadata_on_worker)
    try:
        metadata: dict[str, str] = ray.get(task.remote(pickle.dumps(config)))
    except Exception as e:
        raise task_error(e) from None
    return metadata


class RayPool:
    """Episodes as Ray tasks, at most one per CPU of the cluster in flight; a context
    manager that cancels those still running when it ends."""

    def __init__(self, session: RaySession, config: RecordConfig) -> None:
        self._session, self._config = session, config
        self._pickled = pickle.dumps(config)
        self._task = session.ray.remote(
            num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False
        )(record_on_worker)
        self._running: dict[Any, int] = {}  # task's ObjectRef -> episode index
        self._reports: deque[StepEvent | DoneEvent] = deque()  # of a returned task

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def has_room(self) -> bool:
        # Not while a returned episode is being reported: the schedule learns its steps first.
        return not self._reports and len(self._running) < self._session.cpus

    def start(self, index: int) -> None:
        self._running[self._task.remote(self._pickled, index)] = index

    def running(self) -> bool:
        return bool(self._running or self._reports)

    def event(self) -> StepEvent | DoneEvent | None:
        """The next report, or None after POLL_S; a finished episode's file is written
        into `--out` before its reports. Raises `KnotlogError` when a task failed."""
        if self._reports:
            return self._reports.popleft()
        self._session.watch.poll()
        ray = self._session.ray
        ready, _ = ray.wait(list(self._running), num_returns=1, timeout=POLL_S)
        if not ready:
            return None
        index = self._running.pop(ready[0])
        try:
            recorded: RecordedEpisode = ray.get(ready[0])
        except Exception as e:
            raise KnotlogError(f"episode index {index}: {task_error(e)}") from None
        path = episode_path(self._config, recorded.done.seed)
        write_finished(path, recorded.data, fsync=self._config.fsync)
        self._reports.extend(StepEvent(index, result) for result in recorded.results)
        self._reports.append(DoneEvent(recorded.done))
        return self._reports.popleft()

    def stop(self) -> None:
        """Cancel the tasks still running and give them a moment to clean up after
        themselves (their temporary folders)."""
        ray, running = self._session.ray, list(self._running)
        for ref in running:
            ray.cancel(ref)
        if running:
            ray.wait(running, num_returns=len(running), timeout=JOIN_TIMEOUT_S)
        self._running.clear()
        self._reports.clear()
