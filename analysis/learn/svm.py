"""The classifier of the paper: LIBSVM's C-SVC with a linear kernel (scikit-learn's `SVC`
wraps LIBSVM), multi-class one-versus-one with voting as LIBSVM does it (whatever
`decision_function_shape` says: it only reshapes `decision_function`), after
`BlockScaler`. LIBSVM's defaults otherwise: tolerance 1e-3, shrinking on."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.pipeline import Pipeline
from sklearn.svm import SVC

from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.scaling import BlockScaler

CACHE_SIZE_MB = 500


def block_scaler(blocks: Sequence[Block]) -> BlockScaler:
    """The scaler of `blocks`, span coordinates included (their original widths)."""
    return BlockScaler([(b.start, b.stop) for b in blocks], [b.n_features for b in blocks])


def make_svm(C: float, blocks: Sequence[Block]) -> Pipeline:
    return Pipeline(
        [
            ("scale", block_scaler(blocks)),
            (
                "svm",
                SVC(
                    C=C,
                    kernel="linear",
                    cache_size=CACHE_SIZE_MB,
                    random_state=0,
                ),
            ),
        ]
    )


class VoteScoredSVM(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """An SVM pipeline (`make_gram_svm`'s, or the scalable path's `make_linear_svm`) with a
    `predict_proba` for self-training: a softmax over scikit-learn's one-versus-rest
    transform of the one-vs-one votes (votes plus a bounded share of the summed decision
    values). A ranking of how sure the SVM is, not a calibrated probability: Platt
    scaling needs cross-validation, which a class of one labelled step does not allow.
    `predict` is the SVM's own vote."""

    def __init__(self, svm: Pipeline | None = None) -> None:
        self.svm = svm

    def fit(self, X: Any, y: Any) -> VoteScoredSVM:
        if self.svm is None:
            raise ValueError("VoteScoredSVM needs an SVM pipeline")
        self.pipeline_ = clone(self.svm).fit(X, y)
        self.classes_ = self.pipeline_.classes_
        return self

    def predict(self, X: Any) -> Any:
        return self.pipeline_.predict(X)

    def predict_proba(self, X: Any) -> NDArray[np.float64]:
        scores = np.asarray(self.pipeline_.decision_function(X), dtype=np.float64)
        if scores.ndim == 1:  # two classes: one decision value, positive for classes_[1]
            scores = np.stack([-scores, scores], axis=1)
        scores = np.exp(scores - scores.max(axis=1, keepdims=True))
        out: NDArray[np.float64] = scores / scores.sum(axis=1, keepdims=True)
        return out


def gram_svc(C: float) -> SVC:
    """LIBSVM's C-SVC on a precomputed Gram matrix, as every Gram fit makes it."""
    return SVC(C=C, kernel="precomputed", cache_size=CACHE_SIZE_MB)


class LinearGramSVC(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """LIBSVM's C-SVC with a linear kernel handed to it as a precomputed Gram matrix
    (one BLAS product) instead of LIBSVM computing each dot product itself: the same
    problem and solver as `SVC(kernel="linear")`, so the same fit up to float rounding,
    several times faster once steps have hundreds of values. For cross-validation, where
    no weights are kept; `train` fits `make_svm` for its coefficients."""

    def __init__(self, C: float = 1.0) -> None:
        self.C = C

    def fit(self, X: Any, y: Any) -> LinearGramSVC:
        X = np.ascontiguousarray(X, dtype=np.float64)
        self.svc_ = gram_svc(self.C).fit(X @ X.T, y)
        self.X_fit_ = X
        self.classes_ = self.svc_.classes_
        return self

    def _kernel(self, X: Any) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.asarray(X, dtype=np.float64) @ self.X_fit_.T
        return out

    def decision_function(self, X: Any) -> Any:
        return self.svc_.decision_function(self._kernel(X))

    def pairwise_decisions(self, X: Any) -> NDArray[np.float64]:
        """LIBSVM's decision values (n_samples, n_pairs), positive for the pair's first
        class: the values its vote counts (as `LinearOvO.pairwise_decisions`)."""
        # A shallow copy asked for scikit-learn's one-vs-one shape: `decision_function`
        # reads the shape when called, and the fitted SVC stays as it is.
        svc = copy.copy(self.svc_).set_params(decision_function_shape="ovo")
        values = np.asarray(svc.decision_function(self._kernel(X)), np.float64)
        if values.ndim == 1:  # two classes: scikit-learn's sign is LIBSVM's negated
            out: NDArray[np.float64] = -values[:, None]
            return out
        return values

    def predict(self, X: Any) -> Any:
        return self.svc_.predict(self._kernel(X))


def make_gram_svm(C: float, blocks: Sequence[Block]) -> Pipeline:
    """`make_svm` with `LinearGramSVC` as its SVM: the evaluation's fits."""
    return Pipeline([("scale", block_scaler(blocks)), ("svm", LinearGramSVC(C))])
