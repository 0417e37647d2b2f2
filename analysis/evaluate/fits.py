"""Cross-validation in chunks of splits, so a progress bar can follow it, and the other
fits of an evaluation (the curves' points) one by one. Every fit is independent of the
others, so the chunking, the number of workers and Ray (each fit a task,
`knotlog.analysis.evaluate.ray_folds`) change nothing."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray
from sklearn.base import clone
from sklearn.metrics import get_scorer
from sklearn.model_selection import cross_validate

if TYPE_CHECKING:
    from knotlog.core.cluster import RaySession

Split = tuple[NDArray[np.intp], NDArray[np.intp]]
QUIET = (  # what scikit-learn says on every fold of a dataset with rare classes
    ".*least populated class.*",  # stratified folds of a class of few steps
    ".*Number of classes in training fold.*",  # a training part without a rare class
    ".*no unlabeled samples.*",  # self-training with every step labelled
    ".*k_best is larger than the amount of unlabeled.*",  # its last round takes the rest
    ".*invalid value encountered in divide.*",  # label spreading: a step with no path
    ".*Liblinear failed to converge.*",  # a pair stopped by max_iter: the method says so
)
CHUNK = 4  # splits per cross_validate call: how often the bar moves
R = TypeVar("R")


class Advance(Protocol):
    def advance(self, n: int = 1) -> None: ...


@dataclass(frozen=True)
class Runner:
    """Where folds are fitted: here, in `workers` local processes (scikit-learn's joblib),
    or as tasks of the Ray session `ray`; and the bar that counts them."""

    bar: Advance
    workers: int = 1
    ray: RaySession | None = None

    def advance(self, n: int = 1) -> None:
        self.bar.advance(n)

    def map(
        self, fn: Callable[..., R], shared: Sequence[Any], inputs: Sequence[Sequence[Any]]
    ) -> list[R]:
        """`fn(*shared, *each)` for each of `inputs`, in their order, one fit each on the
        bar: here one after another, or as Ray tasks (`ray_folds.run_tasks`)."""
        if self.ray is not None:
            from knotlog.analysis.evaluate import ray_folds

            return ray_folds.run_tasks(fn, shared, inputs, session=self.ray, bar=self.bar)
        results = []
        for each in inputs:
            results.append(fn(*shared, *each))
            self.advance()
        return results

    def map_parallel(
        self, fn: Callable[..., R], shared: Sequence[Any], inputs: Sequence[Sequence[Any]]
    ) -> list[R]:
        """As `map`, with `workers` local processes (scikit-learn's joblib, as
        `cross_folds` runs them) a chunk of `CHUNK` inputs at a time."""
        if self.ray is not None or self.workers <= 1:
            return self.map(fn, shared, inputs)
        from sklearn.utils.parallel import Parallel, delayed

        results: list[R] = []
        with Parallel(n_jobs=self.workers) as parallel:
            for first in range(0, len(inputs), CHUNK):
                chunk = inputs[first : first + CHUNK]
                results += parallel(delayed(fn)(*shared, *each) for each in chunk)
                self.advance(len(chunk))
        return results


def fit_fold(
    estimator: Any,
    X: Any,
    y: NDArray[Any],
    keep: bool,
    split: Split,
) -> tuple[float, Any]:
    """One split: the test part's accuracy, and the fitted estimator when `keep`."""
    train, test = split
    fitted = clone(estimator).fit(X[train], y[train])
    score = float(get_scorer("accuracy")(fitted, X[test], y[test]))
    return score, fitted if keep else None


def cross_folds(
    estimator: Any,
    X: Any,
    y: NDArray[Any],
    splits: Sequence[Split],
    *,
    run: Runner,
) -> Iterator[dict[str, Any]]:
    """Per split: its `error` on the test part and its `test` indices, in split order.
    `X`: an array or a CSR matrix."""
    if run.ray is not None:
        from knotlog.analysis.evaluate import ray_folds

        yield from ray_folds.cross_folds(estimator, X, y, splits, session=run.ray, bar=run.bar)
        return
    workers = run.workers
    for first in range(0, len(splits), CHUNK):
        chunk = splits[first : first + CHUNK]
        out = cross_validate(
            estimator,
            X,
            y,
            cv=list(chunk),
            scoring="accuracy",
            n_jobs=workers if workers > 1 else None,
            error_score="raise",
        )
        for i, score in enumerate(out["test_score"]):
            yield {"error": 1.0 - float(score), "test": chunk[i][1]}
        run.advance(len(chunk))


@contextmanager
def quiet() -> Iterator[None]:
    """Silence what rare classes make scikit-learn say on every fold (the report gives
    the class counts instead); scikit-learn passes these filters on to its workers."""
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        for message in QUIET:
            warnings.filterwarnings("ignore", message=message)
        yield
