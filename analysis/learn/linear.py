"""The scalable classifier: a linear SVM trained by LIBLINEAR (scikit-learn's `LinearSVC`:
plain hinge loss, dual coordinate descent), one binary problem per pair of classes and
LIBSVM's voting, after `BlockScaler`.

LIBSVM's C-SVC (`knotlog.analysis.learn.svm`) solves its dual on a kernel matrix of
n x n entries; LIBLINEAR's dual coordinate descent keeps the weight vector instead and
touches each stored value of the data once per pass, so a fit costs about passes x
non-zeros, linear in the steps, and works on sparse matrices as they are. The problem
differs from LIBSVM's in one place: LIBLINEAR has no free bias, it appends a constant
feature of value `intercept_scaling` to every step and regularises its weight with the
others (`LinearSettings`). Multi-class is LIBSVM's: for each pair (i, j) of the training
part's sorted classes, i < j, an SVM on the steps of those two classes, positive for i;
a step goes to the class with most votes, the first in class order on a tie
(`knotlog.analysis.model.ovo`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.pipeline import Pipeline
from sklearn.svm._base import _fit_liblinear
from sklearn.utils.multiclass import _ovr_decision_function
from sklearn.utils.validation import check_array, check_is_fitted

from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.solvers import LinearSettings
from knotlog.analysis.learn.svm import block_scaler
from knotlog.analysis.model import ovo

DEFAULTS = LinearSettings()


class LinearOvO(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """LIBLINEAR one-vs-one, on block-scaled features (dense or CSR). Learned: `classes_`,
    `coef_` (n_pairs, n_features) and `intercept_` (n_pairs,) in LIBSVM's orientation
    (positive: the pair's first class), `n_iter_` (passes per pair)."""

    def __init__(
        self, C: float = 1.0, settings: LinearSettings = DEFAULTS, norm: float = 1.0
    ) -> None:
        self.C = C
        self.settings = settings
        self.norm = norm

    def fit(self, X: Any, y: Any) -> LinearOvO:
        X = check_array(X, accept_sparse="csr", dtype=np.float64, order="C")
        y = np.asarray(y)
        self.classes_: NDArray[Any] = np.unique(y)
        coef, intercept, passes = [], [], []
        s = self.settings
        for i, j in ovo.pairs(len(self.classes_)):
            rows = np.flatnonzero((y == self.classes_[i]) | (y == self.classes_[j]))
            # What `LinearSVC(dual=True, ...).fit` runs after validating its input, once
            # per pair here rather than per call: the same solver and numbers (tested).
            # A pair stopped by max_iter is the approximate solution the method states
            # (docs/evaluation.md), not news on every fit: `train` printed dozens.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                w, b, n_iter = _fit_liblinear(
                    X[rows],
                    (y[rows] == self.classes_[i]).astype(np.int64),  # 1: the pair's first class
                    self.C,
                    True,
                    s.intercept_scaling * self.norm,
                    None,
                    "l2",
                    True,
                    0,
                    s.max_iter,
                    s.tol,
                    s.random_state,
                    loss=s.loss,
                )
            coef.append(w[0])  # classes [0, 1]: positive is 1, the pair's first
            intercept.append(float(b[0]))
            passes.append(int(n_iter.max()))
        self.coef_ = np.array(coef, np.float64).reshape(len(coef), X.shape[1])
        self.intercept_ = np.array(intercept, np.float64)
        self.n_iter_ = passes
        return self

    def pairwise_decisions(self, X: Any) -> NDArray[np.float64]:
        """Decision values (n_samples, n_pairs), positive for the pair's first class."""
        check_is_fitted(self, "coef_")
        out: NDArray[np.float64] = np.asarray(X @ self.coef_.T, np.float64) + self.intercept_
        return out

    def decision_function(self, X: Any) -> NDArray[np.float64]:
        """As `SVC.decision_function` gives it: one value per step, positive for
        `classes_[1]`, for two classes; otherwise votes plus a bounded share of the
        summed decision values (scikit-learn's one-vs-rest shape)."""
        values = self.pairwise_decisions(X)
        if len(self.classes_) == 2:
            out: NDArray[np.float64] = -values[:, 0]
            return out
        return np.asarray(_ovr_decision_function(values < 0, -values, len(self.classes_)))

    def predict(self, X: Any) -> NDArray[Any]:
        values = self.pairwise_decisions(X)
        if len(self.classes_) == 1:
            return np.repeat(self.classes_, len(values))
        out: NDArray[Any] = self.classes_[ovo.winners(values, len(self.classes_))]
        return out


def root_mean_square_norm(blocks: Sequence[Block]) -> float:
    """A step's root mean square norm after `BlockScaler`: each block has unit RMS per
    feature of its computed width, so a step's mean squared norm is the total width."""
    return float(np.sqrt(sum(b.n_features for b in blocks)))


def make_linear_svm(
    C: float, blocks: Sequence[Block], settings: LinearSettings = DEFAULTS
) -> Pipeline:
    """`make_svm`'s scaling with `LinearOvO` as its SVM: the scalable path's fits."""
    svm = LinearOvO(C, settings, root_mean_square_norm(blocks))
    return Pipeline([("scale", block_scaler(blocks)), ("svm", svm)])
