"""The choice of C by k-fold grid search, as scikit-learn's `GridSearchCV` makes it for
`make_gram_svm`, with each fold's Gram matrix computed once for the whole grid.

`GridSearchCV` refits the pipeline for every C, so the block scaling and the Gram product
(n_train squared times the features, the main cost of a fit on wide features) are redone
once per grid value. They do not depend on C: here each fold scales its training part and
multiplies once, then LIBSVM solves every C on that matrix. The products are the same
calls on the same arrays as the pipeline's, so scores, the chosen C and the refit model
are identical to `GridSearchCV`'s (tested): mean accuracy over the folds, ties to the
first grid value, the best C refitted on all the data.

`LinearGridSearch` is the same search for the scalable path (`make_linear_svm`): each
fold scaled once, then LIBLINEAR fitted for every C on the scaled matrix (dense or CSR),
as `GridSearchCV` would fit the pipeline for each C, without its per-fit overhead.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.metrics import accuracy_score
from sklearn.pipeline import Pipeline

from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.linear import (
    DEFAULTS,
    LinearOvO,
    make_linear_svm,
    root_mean_square_norm,
)
from knotlog.analysis.learn.solvers import LinearSettings
from knotlog.analysis.learn.svm import block_scaler, gram_svc, make_gram_svm


class GramGridSearch(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """`GridSearchCV(make_gram_svm(...), {"svm__C": C_grid}, cv=cv)` with shared Grams.
    Learned: `best_params_` (`{"svm__C": C}`), `best_index_`, `cv_results_` (`params`,
    `mean_test_score`, `split<k>_test_score`), `best_estimator_`, `classes_`."""

    def __init__(self, C_grid: Sequence[float] = (), blocks: Sequence[Block] = (), cv: Any = None):
        self.C_grid = C_grid
        self.blocks = blocks
        self.cv = cv

    def fit(self, X: Any, y: Any) -> GramGridSearch:
        X = self._matrix(X)
        y = np.asarray(y)
        grid = [float(C) for C in self.C_grid]
        folds = list(self.cv.split(X, y))
        scores = np.zeros((len(grid), len(folds)))
        for k, (train, test) in enumerate(folds):
            scaler = block_scaler(self.blocks).fit(X[train])
            scores[:, k] = self._scores(
                scaler.transform(X[train]), y[train], scaler.transform(X[test]), y[test], grid
            )
        means = np.average(scores, axis=1)  # as GridSearchCV averages the folds
        self.best_index_ = int(np.argmax(means))  # the first of equal means
        self.best_params_ = {"svm__C": grid[self.best_index_]}
        self.cv_results_: dict[str, Any] = {
            "params": [{"svm__C": C} for C in grid],
            "mean_test_score": means,
            **{f"split{k}_test_score": scores[:, k] for k in range(len(folds))},
        }
        self.best_estimator_: Pipeline = self._pipeline(grid[self.best_index_])
        self.best_estimator_.fit(X, y)
        self.classes_: NDArray[Any] = self.best_estimator_.classes_
        return self

    def predict(self, X: Any) -> Any:
        return self.best_estimator_.predict(X)

    def decision_function(self, X: Any) -> Any:
        return self.best_estimator_.decision_function(X)

    def _matrix(self, X: Any) -> Any:
        return np.asarray(X, dtype=np.float64)

    def _scores(
        self, Z_train: Any, y_train: Any, Z_test: Any, y_test: Any, grid: list[float]
    ) -> list[float]:
        """One fold's accuracy for each C of `grid`, from its scaled parts."""
        Z_train = np.ascontiguousarray(Z_train, dtype=np.float64)
        gram = Z_train @ Z_train.T
        cross = np.asarray(Z_test, dtype=np.float64) @ Z_train.T
        return [accuracy_score(y_test, gram_svc(C).fit(gram, y_train).predict(cross)) for C in grid]

    def _pipeline(self, C: float) -> Pipeline:
        return make_gram_svm(C, self.blocks)


class LinearGridSearch(GramGridSearch):
    """`GridSearchCV(make_linear_svm(...), {"svm__C": C_grid}, cv=cv)`, each fold scaled
    once; learns what `GramGridSearch` learns."""

    def __init__(
        self,
        C_grid: Sequence[float] = (),
        blocks: Sequence[Block] = (),
        cv: Any = None,
        settings: LinearSettings = DEFAULTS,
    ):
        super().__init__(C_grid, blocks, cv)
        self.settings = settings

    def _matrix(self, X: Any) -> Any:
        return X  # an array or a CSR matrix, as the pipeline takes it

    def _scores(
        self, Z_train: Any, y_train: Any, Z_test: Any, y_test: Any, grid: list[float]
    ) -> list[float]:
        norm = root_mean_square_norm(self.blocks)
        return [
            accuracy_score(
                y_test, LinearOvO(C, self.settings, norm).fit(Z_train, y_train).predict(Z_test)
            )
            for C in grid
        ]

    def _pipeline(self, C: float) -> Pipeline:
        return make_linear_svm(C, self.blocks, self.settings)
