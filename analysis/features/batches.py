"""Batches of steps, what one Ray task of `knotlog features --ray` computes, and the task
itself: no Ray here (`knotlog.analysis.features.on_ray` submits them), so it runs and is
tested in any process.

A batch is consecutive steps of the plan (`store.plan`), cut into parts, one per episode
it touches; a part is its episode's `EpisodeTask` narrowed to its steps, matching cloud
messages against the whole episode's steps, so a step's vector does not depend on the
batches. The transformers travel as their parameters (kind -> (hash, JSON), as the
`features` table stamps them) and are made again in the task, which checks that they
give the same parameter hash.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from knotlog.analysis import feature_kinds
from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.store import EpisodeResult, EpisodeTask, compute
from knotlog.core.errors import KnotlogError

MAX_BATCH_STEPS = 32  # about 2 s of every kind's work on one core
TASKS_PER_CPU = 4  # fewer, smaller batches than this leave CPUs idle at the end

Params = Mapping[str, tuple[str, str]]  # kind -> (parameter hash, get_params() JSON)


@dataclass(frozen=True)
class Batch:
    """Consecutive steps of the plan: `parts`, one per episode, in plan order."""

    number: int  # its place among the batches
    parts: list[EpisodeTask]

    @property
    def n_steps(self) -> int:
        return sum(len(part.steps) for part in self.parts)


@dataclass(frozen=True)
class BatchResult:
    """A batch's rows, one `EpisodeResult` per part; none when `unreachable`: a part's
    episode file could not be read at its path with the content the index holds."""

    number: int
    results: list[EpisodeResult]
    unreachable: bool = False


def batch_steps(n_steps: int, cpus: int) -> int:
    """Steps per batch: `TASKS_PER_CPU` batches per CPU, at most `MAX_BATCH_STEPS` each."""
    return max(1, min(MAX_BATCH_STEPS, math.ceil(n_steps / (TASKS_PER_CPU * max(cpus, 1)))))


def _part(task: EpisodeTask, steps: list[tuple[int, int, int]]) -> EpisodeTask:
    numbers = [step for step, _, _ in steps]
    return dataclasses.replace(
        task,
        steps=steps,
        kinds={s: task.kinds[s] for s in numbers},
        trajectories={s: task.trajectories[s] for s in numbers if s in task.trajectories},
        clouds=None
        if task.clouds is None
        else {s: task.clouds[s] for s in numbers if s in task.clouds},
        cloud_windows=task.steps if task.cloud_windows is None else task.cloud_windows,
    )


def batches(tasks: Sequence[EpisodeTask], size: int) -> list[Batch]:
    """The plan's steps, in its order, in batches of `size` steps (the last may be short)."""
    out: list[Batch] = []
    parts: list[EpisodeTask] = []
    room = size
    for task in tasks:
        start = 0
        while start < len(task.steps):
            steps = task.steps[start : start + room]
            parts.append(_part(task, steps))
            start += len(steps)
            room -= len(steps)
            if not room:
                out.append(Batch(len(out), parts))
                parts, room = [], size
    if parts:
        out.append(Batch(len(out), parts))
    return out


def estimators(params: Params) -> dict[str, StepFeatures]:
    """The transformers of `params`, made from the registry as the driver made them; a
    `KnotlogError` when one gives another parameter hash (another knotlog's defaults)."""
    made = feature_kinds.make_estimators(
        list(params), {kind: json.loads(text) for kind, (_, text) in params.items()}
    )
    for kind, estimator in made.items():
        if feature_kinds.estimator_hash(kind, estimator) != params[kind][0]:
            raise KnotlogError(
                f"a Ray worker makes {kind} transformers with other parameters than this "
                "driver; install the same knotlog on every node"
            )
    return made


def content_at(path: Path, content_hash: str) -> bytes | None:
    """The file at `path` when this process can read it and it holds the indexed content
    (its SHA-256 is `content_hash`), else None."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    return data if hashlib.sha256(data).hexdigest() == content_hash else None


def compute_batch(batch: Batch, params: Params, *shipped: bytes | None) -> BatchResult:
    """A Ray task: `batch`'s rows. `shipped[i]` is part i's episode file content, sent by
    the driver, or None: then the part's clouds come from the index, or its file is read
    at the driver's path (an unreachable result when it cannot be, to be sent again with
    the file's content)."""
    sources: list[bytes | None] = []
    for part, sent in zip(batch.parts, shipped, strict=True):
        data = sent
        if data is None and part.clouds is None:
            data = content_at(part.path, part.content_hash)
            if data is None:
                return BatchResult(batch.number, [], unreachable=True)
        sources.append(data)
    made = estimators(params)
    return BatchResult(
        batch.number,
        [compute(part, made, data) for part, data in zip(batch.parts, sources, strict=True)],
    )
