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


def cross_folds(
    estimator: Any,
    X: Any,
    y: NDArray[Any],
    splits: Sequence[Split],
    *,
    run: Runner,
    estimators: bool = False,
) -> Iterator[dict[str, Any]]:
    """Per split: its `error` on the test part, with `estimator` and `test` indices when
    `estimators`; in split order. `X`: an array or a CSR matrix."""
    if run.ray is not None:
        from knotlog.analysis.evaluate import ray_folds

        yield from ray_folds.cross_folds(
            estimator, X, y, splits, session=run.ray, bar=run.bar, estimators=estimators
        )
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
            return_estimator=estimators,
            error_score="raise",
        )
        for i, score in enumerate(out["test_score"]):
            row: dict[str, Any] = {"error": 1.0 - float(score), "test": chunk[i][1]}
            if estimators:
                row["estimator"] = out["estimator"][i]
            yield row
        run.advance(len(chunk))


@contextmanager
def quiet() -> Iterator[None]:
    """Silence what rare classes make scikit-learn say on every fold (the report gives
    the class counts instead); scikit-learn passes these filters on to its workers."""
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        for message in QUIET:
            warnings.filterwarnings("ignore", message=message)
        yield
