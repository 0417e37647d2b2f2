"""The label-permutation control: the nested pipeline, unchanged, on shuffled labels.
With the link between features and labels cut, its error must come out near the
max-category error of the same folds; a clearly lower error would mean information leaks
from the test parts into training."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from analysis.evaluate.fits import Advance
from analysis.evaluate.nested import outer_splits, run_one
from analysis.evaluate.prepared import Prepared
from analysis.evaluate.settings import EvaluationSettings


@dataclass(frozen=True)
class PermutationResult:
    feature_set: str
    error: float  # mean over the shuffles
    errors: list[float]  # one per shuffle
    max_category: float  # on the same folds and shuffled labels


def shuffled_labels(y: NDArray[np.str_], seed: int, count: int) -> list[NDArray[np.str_]]:
    rng = np.random.default_rng([seed, 0x5E])  # its own stream: not the splits' seeds
    return [y[rng.permutation(len(y))] for _ in range(count)]


def n_fits(settings: EvaluationSettings, n_sets: int) -> int:
    return n_sets * settings.permutations * settings.outer_folds


def run(
    sets: dict[str, Prepared],
    y: NDArray[np.str_],
    settings: EvaluationSettings,
    bar: Advance,
) -> dict[str, PermutationResult]:
    shuffles = shuffled_labels(y, settings.seed, settings.permutations)
    folds = [outer_splits(labels, settings, repeats=1) for labels in shuffles]
    out = {}
    for name, data in sets.items():
        results = [
            run_one(data, labels, splits, settings, bar)
            for labels, splits in zip(shuffles, folds, strict=True)
        ]
        out[name] = PermutationResult(
            feature_set=name,
            error=float(np.mean([r.error for r in results])),
            errors=[r.error for r in results],
            max_category=float(np.mean([r.max_category for r in results])),
        )
    return out
