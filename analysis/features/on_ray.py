"""`knotlog features --ray`: the plan's steps as Ray tasks over batches
(`knotlog.analysis.features.batches`), their rows back to the driver in plan order, so
that the driver writes the `features` table as with local workers, one episode per
transaction.

The episode files: a task reads each at the driver's path and checks its SHA-256 against
the index's content hash. When it cannot (the worker's machine does not share the
driver's filesystem, or holds another file there) it says so instead of computing, and
from then on the driver ships the bytes of every episode file it sends (`ray.put`, once
per episode, shared by its batches, released when they are done); the batch goes out
again with them. Episodes indexed with `--clouds` need no file.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from knotlog.analysis.features.batches import (
    Batch,
    BatchResult,
    Params,
    batch_steps,
    batches,
    compute_batch,
)
from knotlog.analysis.features.store import EpisodeResult, EpisodeTask
from knotlog.core.cluster import LOCAL, TASK_RETRIES, WATCH_PERIOD_S, RaySession, task_error
from knotlog.schemas.episode_file import file_content

IN_FLIGHT_PER_CPU = 2  # batches sent ahead of the CPUs: none idles, little is held


@dataclass
class RayRun:
    """Where a run computed and what it sent, for the summary; filled in as it goes."""

    session: RaySession
    connect_s: float  # connecting, or starting the local instance
    tasks: int = 0  # batches
    batch_steps: int = 0
    files: int = 0  # episodes whose clouds are in their files (not in the index)
    shipped: int = 0  # of which the driver sent the content
    resent: int = 0  # batches sent again with their files

    def lines(self) -> list[str]:
        """The summary's lines: the cluster, the tasks, how the files reached them."""
        address, cpus = self.session.address, self.session.cpus
        where = "a local Ray instance" if address == LOCAL else f"the Ray cluster at {address}"
        lines = [f"ray        {where}, {cpus} CPUs, connected in {self.connect_s:.2f} s"]
        if not self.tasks:
            return lines
        lines.append(f"tasks      {self.tasks} of at most {self.batch_steps} steps")
        if not self.files:
            files = "none read (clouds from the index)"
        elif not self.shipped:
            files = f"{self.files} read by the workers at the driver's paths"
        else:
            files = (
                f"{self.shipped} of {self.files} shipped by the driver (a worker could not read "
                f"one at the driver's path; {self.resent} tasks sent again)"
            )
        return [*lines, f"files      {files}"]


class InOrder:
    """Batch results as tasks finish, in any order, back as whole episodes in plan order."""

    def __init__(self, todo: Sequence[Batch]) -> None:
        self._left = Counter(part.episode_id for batch in todo for part in batch.parts)
        self._order = list(dict.fromkeys(part.episode_id for b in todo for part in b.parts))
        self._parts: dict[int, dict[int, EpisodeResult]] = {}  # episode -> batch -> rows
        self._next = 0

    def add(self, result: BatchResult) -> tuple[list[int], list[EpisodeResult]]:
        """The episodes `result` completes, and the episodes now due, in plan order."""
        complete = []
        for part in result.results:
            self._parts.setdefault(part.episode_id, {})[result.number] = part
            self._left[part.episode_id] -= 1
            if not self._left[part.episode_id]:
                complete.append(part.episode_id)
        due = []
        while self._next < len(self._order) and not self._left[self._order[self._next]]:
            parts = self._parts.pop(self._order[self._next])
            first = parts[min(parts)]
            rows = [row for number in sorted(parts) for row in parts[number].rows]
            due.append(EpisodeResult(first.episode_id, first.content_hash, rows))
            self._next += 1
        return complete, due


@dataclass
class Shipping:
    """The episode files the driver sends, once `on`: a Ray object per episode."""

    ray: Any
    run: RayRun
    on: bool = False
    refs: dict[int, Any] = field(default_factory=dict)  # episode -> its file's object

    def sources(self, batch: Batch) -> list[Any]:
        """Per part of `batch`: its file's object, or None (read there, or not needed)."""
        out: list[Any] = []
        for part in batch.parts:
            if not self.on or part.clouds is not None:
                out.append(None)
                continue
            if part.episode_id not in self.refs:
                self.refs[part.episode_id] = self.ray.put(file_content(part.path))
                self.run.shipped += 1
            out.append(self.refs[part.episode_id])
        return out

    def release(self, episodes: list[int]) -> None:
        for episode_id in episodes:
            self.refs.pop(episode_id, None)


def compute_all(
    run: RayRun, tasks: Sequence[EpisodeTask], params: Params, *, done: Callable[[int], object]
) -> Iterator[EpisodeResult]:
    """The results of `tasks`, as `store.compute_all` gives them, computed by Ray tasks
    of `run`'s session (`run` records what was sent); `done(n)` as each task's n steps
    finish.

    Raises
    ------
    KnotlogError
        A task failed (its one line; what was yielded before stays yielded).
    """
    session = run.session
    ray = session.ray
    run.batch_steps = batch_steps(sum(len(task.steps) for task in tasks), session.cpus)
    queue = deque(batches(tasks, run.batch_steps))
    run.tasks = len(queue)
    run.files = sum(1 for task in tasks if task.clouds is None)
    order = InOrder(queue)
    remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(compute_batch)
    params_ref = ray.put(dict(params))
    files = Shipping(ray, run)
    running: dict[Any, Batch] = {}
    while queue or running:
        while queue and len(running) < IN_FLIGHT_PER_CPU * session.cpus:
            batch = queue.popleft()
            running[remote.remote(batch, params_ref, *files.sources(batch))] = batch
        ready, _ = ray.wait(list(running), num_returns=1, timeout=WATCH_PERIOD_S)
        session.watch.poll()
        for ref in ready:
            batch = running.pop(ref)
            try:
                result: BatchResult = ray.get(ref)
            except Exception as e:  # the task's error, or its node lost past the retries
                raise task_error(e) from None
            if result.unreachable:
                files.on = True
                run.resent += 1
                queue.appendleft(batch)
                continue
            done(batch.n_steps)
            complete, due = order.add(result)
            files.release(complete)
            yield from due
