"""The paper's protocol (section 3, Table 1), exactly: a linear SVM per C on 20 random
90-10 splits (C in 0.1, 0.01, 0.001) and on leave-one-out (C in 1, 0.01), every feature
set and the max-category guess scored on the same splits. Splits are not stratified: the
paper's were random.

A feature set's rows can come out the same at every C of a protocol. `hard_margin` finds
out why when they do: if on every split the fit at the protocol's smallest C leaves every
dual coefficient below that C, no step is held at the box bound, so the fit is the
hard-margin SVM of a linearly separable training part, the same at any larger C."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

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
from knotlog.analysis.learn.solvers import LIBSVM


@dataclass(frozen=True)
class PaperRow:
    protocol: str  # "90-10" or "loocv"
    C: float
    n_splits: int
    test_size: int  # steps in each split's test part
    max_category: float  # error, as a fraction
    errors: dict[str, float]  # feature set -> mean error over the splits
    # Feature sets whose every split's fit is the hard-margin SVM at every C of the
    # protocol (see the module's docstring): the same predictions at each of its rows.
    hard_margin: tuple[str, ...] = ()


PROTOCOL_NAMES = {"90-10": "90-10% CV", "loocv": "LOOCV"}


def trial_name(protocol: str, C: float) -> str:
    """A Table 1 row's name, as the paper's: "90-10% CV; C = 0.1"."""
    return f"{PROTOCOL_NAMES[protocol]}; C = {C:g}"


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
    return _with_hard_margins(rows, sets, y, settings)


def _with_hard_margins(
    rows: list[PaperRow],
    sets: dict[str, Prepared],
    y: NDArray[np.str_],
    settings: EvaluationSettings,
) -> list[PaperRow]:
    """`rows` with `hard_margin` filled in, checked only for feature sets whose errors are
    equal across a protocol's rows (LIBSVM fits only: LIBLINEAR regularises the bias)."""
    out = []
    for protocol, C, splits in _smallest_c(settings.seed, len(y)):
        mine = [r for r in rows if r.protocol == protocol]
        same = [
            name
            for name, data in sets.items()
            if data.solver == LIBSVM
            and len({r.errors[name] for r in mine}) == 1
            and all(
                hard_margin(svm(C, data, settings.liblinear), data, y, split) for split in splits
            )
        ]
        out += [replace(r, hard_margin=tuple(same)) for r in mine]
    return out


def _smallest_c(seed: int, n_steps: int) -> list[tuple[str, float, list[Split]]]:
    """Per protocol, in `trials` order: its smallest C and its splits."""
    smallest: dict[str, tuple[str, float, list[Split]]] = {}
    for protocol, C, splits in trials(n_steps, seed):
        if protocol not in smallest or smallest[protocol][1] > C:
            smallest[protocol] = (protocol, C, splits)
    return list(smallest.values())


def hard_margin(model: Any, data: Prepared, y: NDArray[np.str_], split: Split) -> bool:
    """Whether `model` (a LIBSVM pipeline at C), fitted on the split's training part,
    holds every dual coefficient below C: then no box constraint binds."""
    train, _ = split
    fitted = model.fit(data.X[train], y[train]).named_steps["svm"].svc_
    return bool(np.max(np.abs(fitted.dual_coef_)) < fitted.C * (1.0 - 1e-9))
