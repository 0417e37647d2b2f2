"""What a Ray task of `features --ray` computes, in this process (no Ray): batches of any
size cover the plan's steps in order, and their rows are an episode's rows computed
whole; a file that is not the indexed one, or transformers of other parameters, are
refused."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from index_support import copy_episodes
from knotlog_runner import run_knotlog

from knotlog.analysis import feature_kinds
from knotlog.analysis.features import batches, store
from knotlog.core.errors import KnotlogError

KINDS = ("tsc", "traj")


@pytest.fixture(scope="module")
def plan(
    recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[list[store.EpisodeTask], batches.Params]:
    """The small recording's plan (every step of `KINDS` to compute), and its parameters."""
    folder = tmp_path_factory.mktemp("batches") / "logs"
    copy_episodes(recorded_one_worker, folder)
    assert run_knotlog("index", str(folder)).returncode == 0
    made = feature_kinds.make_estimators(KINDS)
    params = {
        k: (feature_kinds.estimator_hash(k, e), feature_kinds.params_json(e))
        for k, e in made.items()
    }
    con = store.open_index(folder / "index.duckdb")
    try:
        tasks, _ = store.plan(con, folder / "index.duckdb", {k: h for k, (h, _) in params.items()})
    finally:
        con.close()
    return tasks, params


def rows_of(results: list[store.EpisodeResult]) -> list[tuple[int, int, str, bytes]]:
    return [
        (r.episode_id, step, kind, np.asarray(v).tobytes())
        for r in results
        for step, kind, v in r.rows
    ]


def test_batches_of_any_size_give_the_rows_of_whole_episodes(
    plan: tuple[list[store.EpisodeTask], batches.Params],
) -> None:
    tasks, params = plan
    whole = rows_of([store.compute(task, batches.estimators(params)) for task in tasks])
    n_steps = sum(len(task.steps) for task in tasks)
    assert n_steps >= 4
    for size in (1, 2, 3, n_steps):
        todo = batches.batches(tasks, size)
        assert [b.n_steps for b in todo[:-1]] == [size] * (len(todo) - 1)
        results = [batches.compute_batch(b, params, *[None] * len(b.parts)) for b in todo]
        assert not any(r.unreachable for r in results)
        assert rows_of([part for r in results for part in r.results]) == whole, size


def test_shipped_bytes_give_the_same_rows_and_another_file_is_unreachable(
    plan: tuple[list[store.EpisodeTask], batches.Params], tmp_path: Path
) -> None:
    tasks, params = plan
    (batch,) = batches.batches(tasks[:1], 100)
    read_there = batches.compute_batch(batch, params, None)
    shipped = batches.compute_batch(batch, params, tasks[0].path.read_bytes())
    assert rows_of(shipped.results) == rows_of(read_there.results)
    other = tmp_path / "other.mcap"  # the next episode's file, at this one's path
    other.write_bytes(tasks[1].path.read_bytes())
    moved = batches.Batch(0, [dataclasses.replace(batch.parts[0], path=other)])
    assert batches.compute_batch(moved, params, None) == batches.BatchResult(
        0, [], unreachable=True
    )
    gone = batches.Batch(0, [dataclasses.replace(batch.parts[0], path=tmp_path / "gone")])
    assert batches.compute_batch(gone, params, None).unreachable


def test_transformers_that_give_another_parameter_hash_are_refused(
    plan: tuple[list[store.EpisodeTask], batches.Params],
) -> None:
    _, params = plan
    digest, text = params["tsc"]
    with pytest.raises(KnotlogError, match="makes tsc transformers with other parameters"):
        batches.estimators({"tsc": (digest, text.replace('"T":10', '"T":9'))})


def test_batch_size_gives_each_cpu_a_few_tasks_of_at_most_the_cap() -> None:
    assert batches.batch_steps(6, 2) == 1
    assert batches.batch_steps(300, 2) == 32
    assert batches.batch_steps(100, 1) == 25
    assert batches.batch_steps(100_000, 64) == batches.MAX_BATCH_STEPS
