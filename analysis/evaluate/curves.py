"""Error against data: the learning curve (the nested pipeline trained on growing shares
of each split's training part) and the semi-supervised curve (the paper's section 4: only
a share of the training steps labelled, the rest used unlabelled).

Both use stratified 80-20 splits. The semi-supervised curve fixes C (the one the nested
search chose most often) because a search on a handful of labelled steps is noise;
it compares, on the same labelled subsets, the SVM on the labelled steps alone,
self-training around the same SVM (each round adopts the unlabelled steps it is surest
of, by vote margin, with its predicted labels), and label spreading over a
k-nearest-neighbour graph of the scaled features.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.model_selection import StratifiedShuffleSplit
from sklearn.preprocessing import LabelEncoder
from sklearn.semi_supervised import LabelSpreading, SelfTrainingClassifier

from knotlog.analysis.evaluate.fits import Advance, Split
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
    data: Prepared, y: NDArray[np.str_], settings: EvaluationSettings, bar: Advance
) -> Curve:
    parts = splits(y, settings, settings.curve_splits)
    by_share: list[list[float]] = [[] for _ in settings.curve_train_shares]
    sizes = [0.0] * len(settings.curve_train_shares)
    for s, (train, test) in enumerate(parts):
        for k, share in enumerate(settings.curve_train_shares):
            chosen = train[_subset(y[train], share, settings.seed * 1000 + s)]
            sizes[k] = float(len(chosen))
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*least populated class.*")
                model = grid_search(data, settings, y[chosen]).fit(data.X[chosen], y[chosen])
            by_share[k].append(float(np.mean(model.predict(data.X[test]) != y[test])))
            bar.advance()
    return Curve(
        data.name,
        "supervised",
        sizes,
        [float(np.mean(e)) for e in by_share],
        [float(np.std(e)) for e in by_share],
    )


def semi_supervised(
    data: Prepared,
    y: NDArray[np.str_],
    C: float,
    settings: EvaluationSettings,
    bar: Advance,
) -> list[Curve]:
    encoder = LabelEncoder().fit(y)
    codes = encoder.transform(y).astype(np.int64)
    methods = ("supervised", "self_training", "label_spreading")
    errors: dict[str, list[list[float]]] = {
        m: [[] for _ in settings.labelled_shares] for m in methods
    }
    for s, (train, test) in enumerate(splits(y, settings, settings.semi_splits)):
        for k, share in enumerate(settings.labelled_shares):
            labelled = _subset(y[train], share, settings.seed * 1000 + s)
            partial = np.full(len(train), UNLABELLED, np.int64)
            partial[labelled] = codes[train][labelled]
            X_train, X_test = data.X[train], data.X[test]
            model = svm(C, data, settings.liblinear)
            supervised = VoteScoredSVM(model).fit(X_train[labelled], codes[train][labelled])
            errors["supervised"][k].append(_error(supervised, X_test, codes[test]))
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
            errors["self_training"][k].append(_error(self_training, X_test, codes[test]))
            errors["label_spreading"][k].append(
                _error(spreading, scaler.transform(X_test), codes[test])
            )
            bar.advance()
    shares = [float(s) for s in settings.labelled_shares]
    return [
        Curve(
            data.name,
            m,
            shares,
            [float(np.mean(e)) for e in errors[m]],
            [float(np.std(e)) for e in errors[m]],
        )
        for m in methods
    ]
