"""Nested cross-validation: C chosen by stratified k-fold grid search inside each outer
training part, the outer stratified k-fold repeated with fresh shuffles. Gives the error
with a 95 % interval, the C chosen, and out-of-fold predictions for the confusion matrix.

The interval and the paired test use the corrected repeated k-fold t statistic (Nadeau
and Bengio 2003; Bouckaert and Frank 2004): the folds' errors are not independent (their
training parts overlap), so the variance of their mean is inflated by n_test / n_train.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats
from sklearn.metrics import confusion_matrix, precision_recall_fscore_support
from sklearn.model_selection import RepeatedStratifiedKFold, StratifiedKFold
from sklearn.pipeline import Pipeline

from knotlog.analysis.evaluate.fits import Runner, Split, fit_fold
from knotlog.analysis.evaluate.out_of_fold import FoldPredictions, fold_probabilities
from knotlog.analysis.evaluate.prepared import Prepared, majority_error, svm
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn.search import GramGridSearch, LinearGridSearch
from knotlog.analysis.learn.solvers import LIBLINEAR

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Interval:
    mean: float
    low: float
    high: float
    t: float
    p_value: float  # two-sided, of mean == 0


@dataclass(frozen=True)
class NestedResult:
    feature_set: str
    error: float
    ci_low: float
    ci_high: float
    fold_errors: list[float]
    max_category: float  # on the same outer folds
    chosen_C: dict[str, int]  # C (as text) -> outer folds that chose it
    classes: list[str]
    confusion: list[list[int]]  # rows: true class, columns: predicted; summed over folds
    precision: dict[str, float]
    recall: dict[str, float]


@dataclass(frozen=True)
class PairedTest:
    a: str
    b: str
    test: str
    mean_difference: float  # error of a minus error of b
    ci_low: float
    ci_high: float
    t: float
    p_value: float
    n_folds: int


def outer_splits(y: NDArray[np.str_], settings: EvaluationSettings, repeats: int) -> list[Split]:
    splitter = RepeatedStratifiedKFold(
        n_splits=settings.outer_folds, n_repeats=repeats, random_state=settings.seed
    )
    return list(splitter.split(np.zeros((len(y), 1)), y))


def corrected_interval(values: NDArray[np.float64], test_share: float) -> Interval:
    """Mean of per-fold values with the corrected resampled t interval."""
    k = len(values)
    mean = float(np.mean(values))
    variance = float(np.var(values, ddof=1)) if k > 1 else 0.0
    se = float(np.sqrt((1.0 / k + test_share / (1.0 - test_share)) * variance))
    if se == 0.0:
        return Interval(mean, mean, mean, float("inf") if mean else 0.0, 0.0 if mean else 1.0)
    t = mean / se
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, k - 1)) * se
    p = float(2 * stats.t.sf(abs(t), k - 1))
    return Interval(mean, mean - half, mean + half, t, p)


def inner_folds(y_train: NDArray[np.str_], settings: EvaluationSettings) -> int:
    """Stratified folds possible: at most `settings.inner_folds`, at most the training
    part's largest class's count."""
    return min(settings.inner_folds, int(np.unique(y_train, return_counts=True)[1].max()))


def grid_search(
    data: Prepared, settings: EvaluationSettings, y_train: NDArray[np.str_] | None = None
) -> GramGridSearch | Pipeline:
    """The SVM with C chosen by stratified k-fold grid search, with fewer folds when the
    training part's largest class has fewer steps than folds (k >= 2); without a search
    (C = `settings.fallback_C`) when no class has two steps; LIBSVM's or LIBLINEAR's
    (`GramGridSearch`, `LinearGridSearch`: each as `GridSearchCV` chooses)."""
    folds = settings.inner_folds if y_train is None else inner_folds(y_train, settings)
    if folds < 2:
        return svm(settings.fallback_C, data, settings.liblinear)
    inner = StratifiedKFold(folds, shuffle=True, random_state=settings.seed)
    if data.solver == LIBLINEAR:
        return LinearGridSearch(settings.C_grid, data.blocks, inner, settings.liblinear)
    return GramGridSearch(settings.C_grid, data.blocks, inner)


def n_fits(settings: EvaluationSettings, n_sets: int) -> int:
    return n_sets * settings.outer_folds * settings.outer_repeats


@dataclass(frozen=True)
class Fold:
    """One outer fold as its task gives it back: the test part's error, the C the inner
    search chose, the test steps' predicted labels and, when asked, their predictions
    with calibrated probabilities."""

    error: float
    test: NDArray[np.intp]
    C: float
    predicted: NDArray[Any]
    predictions: FoldPredictions | None


@dataclass(frozen=True)
class FoldTask:
    """What every outer fold's task shares: the grid search, the data and the settings."""

    estimator: Any
    data: Prepared
    y: NDArray[np.str_]
    settings: EvaluationSettings
    calibrated: bool


def nested_fold(task: FoldTask, split: Split) -> Fold:
    """One outer fold (a task of `Runner.map_parallel`): the grid search fitted on the
    training part and scored on the test part as `cross_validate` scores it."""
    data, y, settings = task.data, task.y, task.settings
    score, fitted = fit_fold(task.estimator, data.X, y, True, split)
    train, test = split
    C = float(fitted.best_params_["svm__C"])
    predicted = fitted.predict(data.X[test])
    predictions = None
    if task.calibrated:
        folds = inner_folds(y[train], settings)
        probabilities = fold_probabilities(
            fitted, data, y, split, C=C, folds=folds, settings=settings
        )
        predictions = FoldPredictions(test, predicted, probabilities)
    return Fold(1.0 - score, test, C, predicted, predictions)


def run_folds(
    data: Prepared,
    y: NDArray[np.str_],
    splits: list[Split],
    settings: EvaluationSettings,
    run: Runner,
    *,
    calibrated: bool = False,
) -> list[Fold]:
    """Every outer fold of `splits`, in their order; with `calibrated`, each with its
    test steps' calibrated predictions (`knotlog.analysis.evaluate.out_of_fold`)."""
    task = FoldTask(grid_search(data, settings), data, y, settings, calibrated)
    return run.map_parallel(nested_fold, (task,), [(s,) for s in splits])


def summarise(
    name: str, y: NDArray[np.str_], splits: list[Split], folds: list[Fold]
) -> NestedResult:
    """The nested estimate of feature set `name` from its outer folds."""
    errors = np.array([f.error for f in folds])
    test_share = len(splits[0][1]) / len(y)
    interval = corrected_interval(errors, test_share)
    classes = sorted(set(y.tolist()))
    truth = np.concatenate([y[f.test] for f in folds])
    predicted = np.concatenate([f.predicted for f in folds])
    precision, recall, _, _ = precision_recall_fscore_support(
        truth, predicted, labels=classes, zero_division=0.0
    )
    chosen = Counter(f"{f.C:g}" for f in folds)
    return NestedResult(
        feature_set=name,
        error=interval.mean,
        ci_low=max(interval.low, 0.0),
        ci_high=min(interval.high, 1.0),
        fold_errors=errors.tolist(),
        max_category=float(np.mean([majority_error(y[tr], y[te]) for tr, te in splits])),
        chosen_C=dict(sorted(chosen.items(), key=lambda kv: float(kv[0]))),
        classes=classes,
        confusion=confusion_matrix(truth, predicted, labels=classes).tolist(),
        precision={c: float(p) for c, p in zip(classes, precision, strict=True)},
        recall={c: float(r) for c, r in zip(classes, recall, strict=True)},
    )


def run_one(
    data: Prepared,
    y: NDArray[np.str_],
    splits: list[Split],
    settings: EvaluationSettings,
    run: Runner,
) -> NestedResult:
    return summarise(data.name, y, splits, run_folds(data, y, splits, settings, run))


def paired(a: NestedResult, b: NestedResult, test_share: float) -> PairedTest:
    differences = np.array(a.fold_errors) - np.array(b.fold_errors)
    interval = corrected_interval(differences, test_share)
    return PairedTest(
        a=a.feature_set,
        b=b.feature_set,
        test="corrected repeated k-fold cv t-test (Nadeau & Bengio 2003), two-sided",
        mean_difference=interval.mean,
        ci_low=interval.low,
        ci_high=interval.high,
        t=interval.t,
        p_value=interval.p_value,
        n_folds=len(differences),
    )
