"""Platt-calibrated confidences of a one-vs-one SVM fitted at a given C: each class pair's
sigmoid fitted on out-of-fold decision values (stratified k-fold of the steps given), as
`knotlog train` calibrates its model and `knotlog evaluate` each outer training part of
the nested cross-validation (`knotlog.analysis.evaluate.out_of_fold`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.model_selection import StratifiedKFold
from sklearn.pipeline import Pipeline

from knotlog.analysis.evaluate.fits import quiet
from knotlog.analysis.evaluate.prepared import Prepared
from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.linear import make_linear_svm
from knotlog.analysis.learn.matrices import dense
from knotlog.analysis.learn.solvers import LIBLINEAR, LinearSettings
from knotlog.analysis.learn.svm import make_svm
from knotlog.analysis.model import ovo


@dataclass(frozen=True)
class Fit:
    """What to fit: the solver, the blocks of the columns it is given, LIBLINEAR's settings."""

    solver: str
    blocks: tuple[Block, ...]
    linear: LinearSettings


def fit_pairs(
    C: float, how: Fit, X: Any, y: NDArray[Any]
) -> tuple[Pipeline, NDArray[np.float64], NDArray[np.float64]]:
    """The SVM fitted on (X, y), with its one-vs-one weights and intercepts in LIBSVM's
    orientation."""
    if how.solver == LIBLINEAR:
        pipe = make_linear_svm(C, how.blocks, how.linear).fit(X, y)
        return pipe, pipe["svm"].coef_, pipe["svm"].intercept_
    pipe = make_svm(C, how.blocks).fit(X, y)
    coef, intercept = ovo.pairwise(pipe["svm"])
    return pipe, coef, intercept


def out_of_fold_decisions(
    data: Prepared,
    yi: NDArray[np.int64],
    n_classes: int,
    C: float,
    *,
    folds: int,
    seed: int,
    linear: LinearSettings,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Each step's pairwise decision values from a model fitted without its fold."""
    n_pairs = len(ovo.pairs(n_classes))
    values = np.zeros((len(yi), n_pairs))
    known = np.zeros((len(yi), n_pairs), np.bool_)
    index = {pair: p for p, pair in enumerate(ovo.pairs(n_classes))}
    splitter = StratifiedKFold(folds, shuffle=True, random_state=seed)
    with quiet():
        splits = list(splitter.split(data.X, yi))
    for train, test in splits:
        present = np.unique(yi[train])
        if len(present) < 2:
            continue
        how = Fit(data.solver, data.blocks, linear)
        pipe, coef, intercept = fit_pairs(C, how, data.X[train], yi[train])
        local = ovo.decisions(dense(pipe["scale"].transform(data.X[test])), coef, intercept)
        for q, (a, b) in enumerate(ovo.pairs(len(present))):
            p = index[(int(present[a]), int(present[b]))]
            values[test, p] = local[:, q]
            known[test, p] = True
    return values, known


def platt_sigmoids(
    prepared: Prepared,
    yi: NDArray[np.int64],
    n_classes: int,
    C: float,
    *,
    folds: int,
    seed: int,
    linear: LinearSettings,
) -> tuple[NDArray[np.float64], list[int]]:
    """Each class pair's Platt sigmoid, fitted on out-of-fold decision values of `C`
    (none with fewer than two folds), and how many values each pair had."""
    if folds >= 2:
        values, known = out_of_fold_decisions(
            prepared, yi, n_classes, C, folds=folds, seed=seed, linear=linear
        )
    else:
        values = np.zeros((len(yi), len(ovo.pairs(n_classes))))
        known = np.zeros(values.shape, np.bool_)
    return ovo.calibrate(values, yi, known, n_classes), ovo.pair_counts(yi, known, n_classes)
