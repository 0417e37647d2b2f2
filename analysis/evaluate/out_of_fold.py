"""The nested cross-validation's out-of-fold predictions as data: for every step, feature
set and outer repeat, the label the outer fold's SVM predicted for it, the confidence in
that label and the probability that the step fails, the step being in that fold's test
part (each step is in exactly one test part per repeat).

The probabilities are Platt-calibrated as `knotlog train` calibrates its model
(`knotlog.analysis.model.calibration`), inside the outer training part only: sigmoids
fitted on inner out-of-fold decision values of the C the inner search chose, then the
test steps' one-vs-one decision values of the fold's SVM coupled into class
probabilities (`knotlog.analysis.model.ovo`). No test step informs its own probability.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.evaluate.prepared import Prepared
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn.dataset import Dataset
from knotlog.analysis.model import ovo
from knotlog.analysis.model.calibration import platt_sigmoids
from knotlog.schemas.labels import LABEL_FAILURE as FAILURE

# The label of a step whose post-condition failed (schemas/knotlog/step_result.proto;
# the recorder spells it `LABEL_FAILURE`).


@dataclass(frozen=True)
class FoldProbabilities:
    """One outer fold's test steps, in the test part's order."""

    confidence: NDArray[np.float64]  # the probability of the predicted label
    p_failure: NDArray[np.float64]  # of `FAILURE`; 0 when the training part had none


def fold_probabilities(
    fitted: Any,
    data: Prepared,
    y: NDArray[np.str_],
    split: tuple[NDArray[np.intp], NDArray[np.intp]],
    *,
    C: float,
    folds: int,
    settings: EvaluationSettings,
) -> FoldProbabilities:
    """The calibrated probabilities of one outer fold's test steps.

    Parameters
    ----------
    fitted
        The fold's grid search, fitted on the training part: its `best_estimator_` is a
        scaling and an SVM with `pairwise_decisions` (LIBSVM's or LIBLINEAR's).
    data, y
        The feature set and the labels of every step.
    split
        The fold's training and test positions.
    C
        The C the inner search chose.
    folds
        The inner folds of the calibration (those of the inner search).
    settings
        The evaluation's settings (seed, LIBLINEAR's settings).
    """
    train, test = split
    classes = [str(c) for c in fitted.classes_]
    yi = ovo.class_index(classes, y[train].tolist())
    platt, _ = platt_sigmoids(
        replace(data, X=data.X[train]),
        yi,
        len(classes),
        C,
        folds=folds,
        seed=settings.seed,
        linear=settings.liblinear,
    )
    pipe = fitted.best_estimator_
    values = pipe["svm"].pairwise_decisions(pipe["scale"].transform(data.X[test]))
    probabilities = ovo.probabilities(values, platt)
    voted = ovo.winners(values, len(classes))  # LIBSVM's vote: the fold's `predict`
    failure = (
        probabilities[:, classes.index(FAILURE)] if FAILURE in classes else np.zeros(len(test))
    )
    return FoldProbabilities(
        confidence=probabilities[np.arange(len(test)), voted], p_failure=failure
    )


@dataclass(frozen=True)
class OutOfFold:
    """One feature set's out-of-fold predictions: one entry per step and outer repeat,
    ordered by repeat, then episode_id and step (the index table's rows)."""

    feature_set: str
    repeat: NDArray[np.int64]
    episode_id: NDArray[np.int64]
    step: NDArray[np.int32]
    attempted: NDArray[np.str_]
    label: NDArray[np.str_]
    predicted: NDArray[np.str_]
    confidence: NDArray[np.float64]
    p_failure: NDArray[np.float64]

    @property
    def right(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = self.label == self.predicted
        return out

    @property
    def repeats(self) -> int:
        return len(np.unique(self.repeat))


@dataclass(frozen=True)
class FoldPredictions:
    """What one outer fold's task gives back of its test steps (`test` their positions)."""

    test: NDArray[np.intp]
    predicted: NDArray[Any]
    probabilities: FoldProbabilities


def collect(
    name: str, folds: Sequence[FoldPredictions], dataset: Dataset, outer_folds: int
) -> OutOfFold:
    """The feature set's `OutOfFold` from its folds, in split order (`outer_folds` folds
    a repeat, as `RepeatedStratifiedKFold` gives them)."""
    rows = np.concatenate([f.test for f in folds])
    repeat = np.concatenate(
        [np.full(len(f.test), k // outer_folds, np.int64) for k, f in enumerate(folds)]
    )
    order = np.lexsort((dataset.steps[rows], dataset.episode_ids[rows], repeat))
    rows, repeat = rows[order], repeat[order]

    def joined(part: str) -> NDArray[Any]:
        values = [getattr(f.probabilities, part) for f in folds]
        return np.concatenate(values)[order]

    predicted = np.concatenate([np.asarray(f.predicted, np.str_) for f in folds])[order]
    return OutOfFold(
        feature_set=name,
        repeat=repeat,
        episode_id=dataset.episode_ids[rows],
        step=dataset.steps[rows],
        attempted=dataset.attempted[rows],
        label=dataset.labels[rows],
        predicted=predicted,
        confidence=joined("confidence"),
        p_failure=joined("p_failure"),
    )
