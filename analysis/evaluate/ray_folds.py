"""An evaluation's fits as Ray tasks (`knotlog evaluate --ray`): `run_tasks` runs one
function over many inputs, one task each, and gives the results back in input order
whatever order the tasks finish in; the cross-validation folds and the curves' points
(`knotlog.analysis.evaluate.curves`) go through it.

A fold's task fits a clone of the estimator (a grid search fits its whole grid inside its
fold's task) on the split's training part and scores it on the test part, exactly as
scikit-learn's `cross_validate` does in `knotlog.analysis.evaluate.fits`: the same clone,
the same rows, the same `accuracy` scorer, so the same numbers to the last digit.

What the tasks share (the data) goes to the object store once per call and every task
reads it from there. A task whose worker or node dies runs again (`TASK_RETRIES`); the
session's watch names a lost node in one line.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from numpy.typing import NDArray

from knotlog.analysis.evaluate.fits import Advance, Split, fit_fold, quiet
from knotlog.core.cluster import TASK_RETRIES, WATCH_PERIOD_S, RaySession, task_error

R = TypeVar("R")


def _quietly(fn: Callable[..., R], *args: Any) -> R:
    """A task: `fn(*args)` silenced as the driver's fits are (`quiet`)."""
    with quiet():
        return fn(*args)


def run_tasks(
    fn: Callable[..., R],
    shared: Sequence[Any],
    inputs: Sequence[Sequence[Any]],
    *,
    session: RaySession,
    bar: Advance,
) -> list[R]:
    """`fn(*shared, *each)` for each of `inputs`, one Ray task each (`fn` a module-level
    function), in `inputs`' order; `bar` advances by one per task done."""
    ray = session.ray
    task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(_quietly)
    refs = [ray.put(value) for value in shared]
    pending = [task.remote(fn, *refs, *each) for each in inputs]
    position = {ref: i for i, ref in enumerate(pending)}
    results: list[Any] = [None] * len(pending)
    waiting = list(pending)
    try:
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=len(waiting), timeout=WATCH_PERIOD_S)
            for ref in done:
                results[position[ref]] = ray.get(ref)
            if done:
                bar.advance(len(done))
            session.watch.poll()
    except ray.exceptions.RayError as e:
        raise task_error(e) from None
    finally:
        for ref in waiting:
            ray.cancel(ref)
    return results


def cross_folds(
    estimator: Any,
    X: Any,
    y: NDArray[Any],
    splits: Sequence[Split],
    *,
    session: RaySession,
    bar: Advance,
) -> Iterator[dict[str, Any]]:
    """`knotlog.analysis.evaluate.fits.cross_folds`'s rows, each split fitted by a task."""
    shared = (estimator, X, y, False)
    results = run_tasks(fit_fold, shared, [(s,) for s in splits], session=session, bar=bar)
    for (_, test), (score, _) in zip(splits, results, strict=True):
        yield {"error": 1.0 - score, "test": test}
