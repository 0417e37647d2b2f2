"""A feature set ready for the SVM of a solver, with its unit blocks: for LIBSVM its
matrix in span coordinates (same kernel values, see `knotlog.analysis.learn.span`); for
LIBLINEAR the features as computed, as a CSR matrix when mostly zeros (the shape-context
histograms: about 1 % of their values are non-zero), so a fit's cost is the non-zeros'."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from sklearn.pipeline import Pipeline

from knotlog.analysis.learn.dataset import Block, Dataset
from knotlog.analysis.learn.linear import make_linear_svm
from knotlog.analysis.learn.matrices import SPARSE_BELOW, dense, fill
from knotlog.analysis.learn.solvers import LIBLINEAR, LIBSVM, LinearSettings
from knotlog.analysis.learn.span import span_coordinates
from knotlog.analysis.learn.svm import make_gram_svm


@dataclass(frozen=True)
class Prepared:
    name: str
    X: Any  # (n_steps, columns): an array, or for LIBLINEAR maybe a CSR matrix
    blocks: tuple[Block, ...]
    n_features: int  # of the feature set as computed, before the span coordinates
    solver: str = LIBSVM


def prepare(dataset: Dataset, names: tuple[str, ...], solver: str = LIBSVM) -> dict[str, Prepared]:
    out = {}
    for name in names:
        matrix = dataset.features[name]
        n_features = matrix.values.shape[1]
        if solver == LIBLINEAR:
            # CSR below SPARSE_BELOW non-zero: a pass then costs the non-zeros.
            X: Any = matrix.values
            if fill(X) >= SPARSE_BELOW:
                X = dense(X)
            elif not sparse.issparse(X):
                X = sparse.csr_matrix(X)
            out[name] = Prepared(name, X, matrix.blocks, n_features, solver)
        else:
            X, blocks = span_coordinates(matrix.values, matrix.blocks)
            out[name] = Prepared(name, X, blocks, n_features, solver)
    return out


def svm(C: float, data: Prepared, linear: LinearSettings) -> Pipeline:
    """The SVM that fits `data` with C fixed: LIBSVM on a Gram matrix or LIBLINEAR."""
    if data.solver == LIBLINEAR:
        return make_linear_svm(C, data.blocks, linear)
    return make_gram_svm(C, data.blocks)


def majority_error(y_train: NDArray[np.str_], y_test: NDArray[np.str_]) -> float:
    """The error of always guessing the training part's most common class (ties: the
    first in sorted order, as scikit-learn's DummyClassifier does)."""
    names, counts = np.unique(y_train, return_counts=True)
    guess = names[int(np.argmax(counts))]
    return float(np.mean(y_test != guess))


def strata(y: NDArray[np.str_], min_count: int) -> NDArray[np.str_]:
    """Labels to stratify splits by: classes of fewer than `min_count` steps join the
    most common class's stratum (a split cannot stratify a class of one step)."""
    names, counts = np.unique(y, return_counts=True)
    rare = names[counts < min_count]
    out: NDArray[np.str_] = np.where(np.isin(y, rare), names[int(np.argmax(counts))], y)
    return out
