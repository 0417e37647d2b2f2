"""Error against data: the learning curve (the nested pipeline trained on growing shares
of each split's training part) and the semi-supervised curve (the paper's section 4: only
a share of the training steps labelled, the rest used unlabelled).

Both use stratified 80-20 splits. The semi-supervised curve fixes C (the one the nested
search chose most often) because a search on a handful of labelled steps is noise;
it compares, on the same labelled subsets, the SVM on the labelled steps alone,
self-training around the same SVM (each round adopts the unlabelled steps it is surest
of, by vote margin, with its predicted labels), and label spreading over a
k-nearest-neighbour graph of the scaled features.

Each point of a split (a share) is one fit of the `Runner`: here, or a Ray task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.model_selection import StratifiedShuffleSplit
from sklearn.preprocessing import LabelEncoder
from sklearn.semi_supervised import LabelSpreading, SelfTrainingClassifier

from knotlog.analysis.evaluate.fits import Runner, Split
from knotlog.analysis.evaluate.nested import grid_search
from knotlog.analysis.evaluate.prepared import Prepared, strata, svm
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn.svm import VoteScoredSVM, block_scaler

TEST_SHARE = 0.2
UNLABELLED = -1


@dataclass(frozen=True)
class Curve:
    feature_set: str
    method: str  # "supervised", "self_training", "label_spreading"
    x: list[float]  # training steps (learning curve) or labelled share (semi-supervised)
    error: list[float]  # mean over the splits
    std: list[float]


def splits(y: NDArray[np.str_], settings: EvaluationSettings, count: int) -> list[Split]:
    splitter = StratifiedShuffleSplit(count, test_size=TEST_SHARE, random_state=settings.seed)
    return list(splitter.split(np.zeros((len(y), 1)), strata(y, 2)))


def _subset(y_train: NDArray[np.str_], share: float, seed: int) -> NDArray[np.intp]:
    """Positions of a stratified `share` of y_train (all of it at 1)."""
    if share >= 1.0:
        return np.arange(len(y_train))
    rng = np.random.default_rng(seed)
    picked = []
    for label in np.unique(y_train):
        members = np.flatnonzero(y_train == label)
        take = max(1, round(share * len(members)))
        picked.append(rng.choice(members, size=take, replace=False))
    return np.sort(np.concatenate(picked))


def _error(model: object, X: NDArray[np.float64], y: NDArray[np.int64]) -> float:
    return float(np.mean(model.predict(X) != y))  # type: ignore[attr-defined]


def n_fits(settings: EvaluationSettings, n_sets: int) -> int:
    return n_sets * (
        settings.curve_splits * len(settings.curve_train_shares)
        + settings.semi_splits * len(settings.labelled_shares)
    )


def learning_curve(
    data: Prepared, y: NDArray[np.str_], settings: EvaluationSettings, run: Runner
) -> Curve:
    shares = settings.curve_train_shares
    points = [  # (training steps, test steps) per split and share, split by split
        (train[_subset(y[train], share, settings.seed * 1000 + s)], test)
        for s, (train, test) in enumerate(splits(y, settings, settings.curve_splits))
        for share in shares
    ]
    errors = run.map(_learning_point, (data, y, settings), points)
    by_share = [errors[k :: len(shares)] for k in range(len(shares))]
    return Curve(
        data.name,
        "supervised",
        [float(len(chosen)) for chosen, _ in points[-len(shares) :]],  # the last split's
        [float(np.mean(e)) for e in by_share],
        [float(np.std(e)) for e in by_share],
    )


def _learning_point(
    data: Prepared,
    y: NDArray[np.str_],
    settings: EvaluationSettings,
    chosen: NDArray[np.intp],
    test: NDArray[np.intp],
) -> float:
    """The nested pipeline trained on the steps `chosen`: its error on `test`."""
    model = grid_search(data, settings, y[chosen]).fit(data.X[chosen], y[chosen])
    return float(np.mean(model.predict(data.X[test]) != y[test]))


METHODS = ("supervised", "self_training", "label_spreading")


@dataclass(frozen=True)
class SemiData:
    """What every point of the semi-supervised curve shares: the data, the labels as
    codes, the fixed C."""

    data: Prepared
    codes: NDArray[np.int64]
    C: float
    settings: EvaluationSettings


def semi_supervised(
    data: Prepared,
    y: NDArray[np.str_],
    C: float,
    settings: EvaluationSettings,
    run: Runner,
) -> list[Curve]:
    codes = LabelEncoder().fit(y).transform(y).astype(np.int64)
    shares = settings.labelled_shares
    points = [  # (training part, test part, its labelled steps) per split and share
        (train, test, _subset(y[train], share, settings.seed * 1000 + s))
        for s, (train, test) in enumerate(splits(y, settings, settings.semi_splits))
        for share in shares
    ]
    errors = run.map(_semi_point, (SemiData(data, codes, C, settings),), points)
    curves = []
    for m, method in enumerate(METHODS):
        by_share = [[e[m] for e in errors[k :: len(shares)]] for k in range(len(shares))]
        curves.append(
            Curve(
                data.name,
                method,
                [float(share) for share in shares],
                [float(np.mean(e)) for e in by_share],
                [float(np.std(e)) for e in by_share],
            )
        )
    return curves


def _semi_point(
    shared: SemiData,
    train: NDArray[np.intp],
    test: NDArray[np.intp],
    labelled: NDArray[np.intp],
) -> tuple[float, float, float]:
    """The test errors of `METHODS` with only the `labelled` positions of `train` labelled."""
    data, codes, settings = shared.data, shared.codes, shared.settings
    partial = np.full(len(train), UNLABELLED, np.int64)
    partial[labelled] = codes[train][labelled]
    X_train, X_test = data.X[train], data.X[test]
    model = svm(shared.C, data, settings.liblinear)
    supervised = VoteScoredSVM(model).fit(X_train[labelled], codes[train][labelled])
    self_training = SelfTrainingClassifier(
        VoteScoredSVM(model),
        criterion="k_best",
        k_best=max(1, round(settings.self_training_share * len(train))),
        max_iter=settings.self_training_rounds,
    ).fit(X_train, partial)
    scaler = block_scaler(data.blocks).fit(X_train)
    spreading = LabelSpreading(kernel="knn", n_neighbors=settings.spreading_neighbours).fit(
        scaler.transform(X_train), partial
    )
    return (
        _error(supervised, X_test, codes[test]),
        _error(self_training, X_test, codes[test]),
        _error(spreading, scaler.transform(X_test), codes[test]),
    )
