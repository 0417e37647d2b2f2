"""A feature set ready for the SVM: its matrix in span coordinates (same kernel values,
see `knotlog.analysis.learn.span`) with its unit blocks, and the labels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.learn.dataset import Block, Dataset
from knotlog.analysis.learn.span import span_coordinates


@dataclass(frozen=True)
class Prepared:
    name: str
    X: NDArray[np.float64]
    blocks: tuple[Block, ...]
    n_features: int  # of the feature set as computed, before the span coordinates


def prepare(dataset: Dataset, names: tuple[str, ...]) -> dict[str, Prepared]:
    out = {}
    for name in names:
        matrix = dataset.features[name]
        X, blocks = span_coordinates(matrix.values, matrix.blocks)
        out[name] = Prepared(name, X, blocks, matrix.values.shape[1])
    return out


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
