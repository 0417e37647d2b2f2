"""Cross-validation folds as Ray tasks (`knotlog evaluate --ray`): one task per split,
each fitting a clone of the estimator (a grid search fits its whole grid inside its
fold's task) on the split's training part and scoring it on the test part, exactly as
scikit-learn's `cross_validate` does in `knotlog.analysis.evaluate.fits`: the same
clone, the same rows, the same `accuracy` scorer, so the same numbers to the last digit.

The data goes to the object store once per call and every task reads it from there; the
tasks are collected in split order whatever order they finish in. A task whose worker or
node dies runs again (`TASK_RETRIES`); the session's watch names a lost node in one line.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from numpy.typing import NDArray
from sklearn.base import clone
from sklearn.metrics import get_scorer

from knotlog.analysis.evaluate.fits import Advance, Split, quiet
from knotlog.core.cluster import TASK_RETRIES, WATCH_PERIOD_S, RaySession, task_error


def fit_fold(
    estimator: Any,
    X: Any,
    y: NDArray[Any],
    split: Split,
    keep: bool,
) -> tuple[float, Any]:
    """One split: the test part's accuracy, and the fitted estimator when `keep`."""
    train, test = split
    with quiet():
        fitted = clone(estimator).fit(X[train], y[train])
        score = float(get_scorer("accuracy")(fitted, X[test], y[test]))
    return score, fitted if keep else None


def cross_folds(
    estimator: Any,
    X: Any,
    y: NDArray[Any],
    splits: Sequence[Split],
    *,
    session: RaySession,
    bar: Advance,
    estimators: bool,
) -> Iterator[dict[str, Any]]:
    """`knotlog.analysis.evaluate.fits.cross_folds`'s rows, each split fitted by a task."""
    ray = session.ray
    task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(fit_fold)
    X_ref, y_ref = ray.put(X), ray.put(y)
    pending = [task.remote(estimator, X_ref, y_ref, split, estimators) for split in splits]
    position = {ref: i for i, ref in enumerate(pending)}
    results: list[tuple[float, Any] | None] = [None] * len(pending)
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
    for (_, test), result in zip(splits, results, strict=True):
        assert result is not None
        score, fitted = result
        row: dict[str, Any] = {"error": 1.0 - score, "test": test}
        if estimators:
            row["estimator"] = fitted
        yield row
