"""Cross-validation in chunks of splits, so a progress bar can follow it. Every fold is
independent of the others, so the chunking and the number of workers change nothing."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from sklearn.model_selection import cross_validate

Split = tuple[NDArray[np.intp], NDArray[np.intp]]
CHUNK = 4  # splits per cross_validate call: how often the bar moves


class Advance(Protocol):
    def advance(self, n: int = 1) -> None: ...


def cross_folds(
    estimator: Any,
    X: NDArray[np.float64],
    y: NDArray[Any],
    splits: Sequence[Split],
    *,
    bar: Advance,
    workers: int,
    estimators: bool = False,
) -> Iterator[dict[str, Any]]:
    """Per split: its `error` on the test part, with `estimator` and `test` indices when
    `estimators`; in split order."""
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
        bar.advance(len(chunk))
