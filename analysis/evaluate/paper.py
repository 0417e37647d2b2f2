"""The paper's protocol (section 3, Table 1), exactly: a linear SVM per C on 20 random
90-10 splits (C in 0.1, 0.01, 0.001) and on leave-one-out (C in 1, 0.01), every feature
set and the max-category guess scored on the same splits. Splits are not stratified: the
paper's were random."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.model_selection import LeaveOneOut, ShuffleSplit

from knotlog.analysis.evaluate.fits import Runner, Split, cross_folds
from knotlog.analysis.evaluate.prepared import Prepared, majority_error, svm
from knotlog.analysis.evaluate.settings import (
    PAPER_90_10_C,
    PAPER_LOOCV_C,
    PAPER_RUNS,
    PAPER_TEST_SHARE,
    EvaluationSettings,
)


@dataclass(frozen=True)
class PaperRow:
    protocol: str  # "90-10" or "loocv"
    C: float
    n_splits: int
    test_size: int  # steps in each split's test part
    max_category: float  # error, as a fraction
    errors: dict[str, float]  # feature set -> mean error over the splits


def ninety_ten_splits(n_steps: int, seed: int) -> list[Split]:
    splitter = ShuffleSplit(n_splits=PAPER_RUNS, test_size=PAPER_TEST_SHARE, random_state=seed)
    return list(splitter.split(np.zeros((n_steps, 1))))


def loocv_splits(n_steps: int) -> list[Split]:
    return list(LeaveOneOut().split(np.zeros((n_steps, 1))))


def trials(n_steps: int, seed: int) -> list[tuple[str, float, list[Split]]]:
    ninety_ten = ninety_ten_splits(n_steps, seed)
    loocv = loocv_splits(n_steps)
    return [("90-10", C, ninety_ten) for C in PAPER_90_10_C] + [
        ("loocv", C, loocv) for C in PAPER_LOOCV_C
    ]


def n_fits(n_steps: int, n_sets: int) -> int:
    return n_sets * (len(PAPER_90_10_C) * PAPER_RUNS + len(PAPER_LOOCV_C) * n_steps)


def run(
    sets: dict[str, Prepared],
    y: NDArray[np.str_],
    settings: EvaluationSettings,
    run: Runner,
) -> list[PaperRow]:
    rows = []
    for protocol, C, splits in trials(len(y), settings.seed):
        errors = {}
        for name, data in sets.items():
            model = svm(C, data, settings.liblinear)
            folds = cross_folds(model, data.X, y, splits, run=run)
            errors[name] = float(np.mean([f["error"] for f in folds]))
        majority = float(np.mean([majority_error(y[tr], y[te]) for tr, te in splits]))
        rows.append(PaperRow(protocol, C, len(splits), len(splits[0][1]), majority, errors))
    return rows
