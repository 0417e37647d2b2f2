"""The scikit-learn conventions the feature transformers share.

Input is a sequence of `StepSample`s, not an array, so `n_features_in_` does not apply;
the output is a float64 array (n_samples, n_features_out_) whose layout depends only on the
parameters, so every step's vector lines up with every other's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from analysis.features.samples import StepSample


def as_samples(X: Any) -> list[StepSample]:
    """X as a list of StepSample, or a TypeError naming what was passed instead."""
    if isinstance(X, StepSample):
        raise TypeError("expected a sequence of StepSample, got a single StepSample")
    samples = list(X)
    for sample in samples:
        if not isinstance(sample, StepSample):
            raise TypeError(f"expected a sequence of StepSample, got {type(sample).__name__}")
    return samples


def check_grippers(grippers: Any) -> tuple[str, ...]:
    if isinstance(grippers, str) or not all(isinstance(g, str) for g in grippers):
        raise ValueError(f"grippers must be a sequence of names, got {grippers!r}")
    names = tuple(grippers)
    if not names or len(set(names)) != len(names):
        raise ValueError(f"grippers must be distinct and non-empty, got {grippers!r}")
    return names


def check_positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


class StepFeatures(TransformerMixin, BaseEstimator):  # type: ignore[misc]
    """Base: `fit` validates the parameters and fixes the layout; `transform` is per step."""

    def fit(self, X: Sequence[StepSample], y: Any = None) -> StepFeatures:
        as_samples(X)
        self._validate_params_()
        self.feature_names_out_ = np.asarray(self._feature_names(), dtype=object)
        self.n_features_out_ = len(self.feature_names_out_)
        return self

    def transform(self, X: Sequence[StepSample]) -> NDArray[np.float64]:
        check_is_fitted(self, "n_features_out_")
        out = np.zeros((0, self.n_features_out_))
        rows = [self._transform_one(sample) for sample in as_samples(X)]
        return np.vstack(rows) if rows else out

    def get_feature_names_out(self, input_features: Any = None) -> NDArray[np.object_]:
        check_is_fitted(self, "n_features_out_")
        names: NDArray[np.object_] = self.feature_names_out_.copy()
        return names

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False  # input: a list of StepSample
        tags.requires_fit = True
        return tags

    # Subclasses implement these three.
    def _validate_params_(self) -> None:
        raise NotImplementedError

    def _feature_names(self) -> list[str]:
        raise NotImplementedError

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        raise NotImplementedError
