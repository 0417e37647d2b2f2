"""The scikit-learn conventions the feature transformers share.

Input is a sequence of `StepSample`s, not an array, so `n_features_in_` does not apply;
the output is a float64 array (n_samples, n_features_out_) whose layout depends only on the
parameters, so every step's vector lines up with every other's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from knotlog.analysis.features.constraints import Range, check_memory, check_ranges
from knotlog.analysis.features.samples import StepSample


def as_samples(X: Any) -> list[StepSample]:
    """X as a list of StepSample, or a TypeError naming what was passed instead."""
    if isinstance(X, StepSample):
        raise TypeError("expected a sequence of StepSample, got a single StepSample")
    samples = list(X)
    for sample in samples:
        if not isinstance(sample, StepSample):
            raise TypeError(f"expected a sequence of StepSample, got {type(sample).__name__}")
    return samples


class StepFeatures(TransformerMixin, BaseEstimator):  # type: ignore[misc]
    """Base: `fit` validates the parameters and fixes the layout; `transform` is per step.

    Each subclass declares its parameters' ranges in `_parameter_ranges` and the
    parameters its number of values depends on in `_sizing`; `fit` checks both (see
    `knotlog.analysis.features.constraints`) before it allocates anything. scikit-learn's
    convention is to validate in `fit`, not in `__init__` or `set_params`."""

    _parameter_ranges: ClassVar[Mapping[str, Range]] = {}
    _sizing: ClassVar[tuple[str, ...]] = ()

    def check_params(self) -> None:
        """A one-line `ValueError` for a parameter outside its range, or a parameter set
        whose step would take more memory than `constraints.MAX_STEP_BYTES`; sets the
        learned attributes the layout is made from. Allocates nothing."""
        params = self.get_params(deep=False)
        check_ranges(self._parameter_ranges, params)
        self._validate_params_()
        check_memory(self._n_values(), {name: params[name] for name in self._sizing})

    def unit_blocks(self, kind: str, n_features: int) -> list[tuple[str, int, int]]:
        """The column ranges `(name, start, stop)` of this kind's `n_features` columns that
        share a unit; the SVM's scaling gives each one factor. One block, named after the
        kind, unless the transformer's layout says otherwise."""
        return [(kind, 0, n_features)]

    def fit(self, X: Sequence[StepSample], y: Any = None) -> StepFeatures:
        as_samples(X)
        self.check_params()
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

    # Subclasses implement these four.
    def _validate_params_(self) -> None:
        """What the ranges do not say (relations between parameters); learned attributes."""
        raise NotImplementedError

    def _n_values(self) -> int:
        """The number of values per step, computed without building the layout."""
        raise NotImplementedError

    def _feature_names(self) -> list[str]:
        raise NotImplementedError

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        raise NotImplementedError
