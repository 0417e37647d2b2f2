"""The label-permutation control: the nested pipeline, unchanged, on shuffled labels.
With the link between features and labels cut, its error must come out near the
max-category error of the same folds; a clearly lower error would mean information leaks
from the test parts into training.

On a dataset larger than `settings.permutation_max_steps` the control runs on a stratified
random subset of that many steps: its expected error is the max category at any size,
while LIBSVM's cost on labels it cannot separate grows faster than n squared (at the top
of the C grid a shuffled-label fit on 1,000 steps takes about 40 s against 2 s for the
real labels)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from sklearn.model_selection import StratifiedShuffleSplit

from knotlog.analysis.evaluate.fits import Runner
from knotlog.analysis.evaluate.nested import outer_splits, run_one
from knotlog.analysis.evaluate.prepared import Prepared, strata
from knotlog.analysis.evaluate.settings import EvaluationSettings


@dataclass(frozen=True)
class PermutationResult:
    feature_set: str
    error: float  # mean over the shuffles
    errors: list[float]  # one per shuffle
    max_category: float  # on the same folds and shuffled labels
    n_steps: int  # steps the control ran on (a subset on large datasets)


def shuffled_labels(y: NDArray[np.str_], seed: int, count: int) -> list[NDArray[np.str_]]:
    rng = np.random.default_rng([seed, 0x5E])  # its own stream: not the splits' seeds
    return [y[rng.permutation(len(y))] for _ in range(count)]


def control_steps(y: NDArray[np.str_], settings: EvaluationSettings) -> NDArray[np.intp]:
    """Positions of the steps the control runs on: all of them, or a stratified random
    `settings.permutation_max_steps` of them (seeded, in dataset order)."""
    if len(y) <= settings.permutation_max_steps:
        return np.arange(len(y))
    splitter = StratifiedShuffleSplit(
        1, train_size=settings.permutation_max_steps, random_state=settings.seed
    )
    picked, _ = next(splitter.split(np.zeros((len(y), 1)), strata(y, 2)))
    return np.sort(picked)


def n_fits(settings: EvaluationSettings, n_sets: int) -> int:
    return n_sets * settings.permutations * settings.outer_folds


def run(
    sets: dict[str, Prepared],
    y: NDArray[np.str_],
    settings: EvaluationSettings,
    run: Runner,
) -> dict[str, PermutationResult]:
    rows = control_steps(y, settings)
    shuffles = shuffled_labels(y[rows], settings.seed, settings.permutations)
    folds = [outer_splits(labels, settings, repeats=1) for labels in shuffles]
    out = {}
    for name, data in sets.items():
        subset = replace(data, X=data.X[rows])
        results = [
            run_one(subset, labels, splits, settings, run)
            for labels, splits in zip(shuffles, folds, strict=True)
        ]
        out[name] = PermutationResult(
            feature_set=name,
            error=float(np.mean([r.error for r in results])),
            errors=[r.error for r in results],
            max_category=float(np.mean([r.max_category for r in results])),
            n_steps=len(rows),
        )
    return out
