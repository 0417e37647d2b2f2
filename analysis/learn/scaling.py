"""`BlockScaler`: one factor per block of features that share a unit.

Each block is divided by the root mean square of its entries over the training steps, so
that on average every feature has unit RMS, as after per-feature standardisation (and C
means what it does in LIBSVM practice on scaled data), while the bins of one histogram
keep their relative sizes: a per-feature scaler would blow rare shape-context bins up to
the size of common ones. The factors are learned in
`fit`, so inside cross-validation they come from the training part only. Dense arrays and
CSR matrices (the scalable path's sparse features) alike; a CSR matrix stays one.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data


class BlockScaler(TransformerMixin, BaseEstimator):  # type: ignore[misc]
    """`blocks`: (start, stop) column ranges tiling the columns, None meaning one block;
    `widths`: each block's number of features as computed, when the columns are span
    coordinates of a wider block (see `knotlog.analysis.learn.span`); None: stop - start."""

    def __init__(
        self,
        blocks: Sequence[tuple[int, int]] | None = None,
        widths: Sequence[int] | None = None,
    ) -> None:
        self.blocks = blocks
        self.widths = widths

    def _ranges(self, n_features: int) -> list[tuple[int, int]]:
        ranges = [(0, n_features)] if self.blocks is None else [tuple(b) for b in self.blocks]
        covered = sorted(ranges)
        if (
            covered[0][0] != 0
            or covered[-1][1] != n_features
            or any(a[1] != b[0] for a, b in itertools.pairwise(covered))
        ):
            raise ValueError(f"blocks {self.blocks!r} do not tile {n_features} columns")
        return [(int(a), int(b)) for a, b in ranges]

    def fit(self, X: Any, y: Any = None) -> BlockScaler:
        X = validate_data(self, X, dtype=np.float64, accept_sparse="csr")
        self.ranges_ = self._ranges(X.shape[1])
        scale = np.ones(X.shape[1])
        widths = [b - a for a, b in self.ranges_] if self.widths is None else self.widths
        if len(widths) != len(self.ranges_):
            raise ValueError(f"{len(widths)} widths for {len(self.ranges_)} blocks")
        columns = _column_squares(X) if sparse.issparse(X) else None
        n_steps = X.shape[0]
        for (a, b), width in zip(self.ranges_, widths, strict=True):
            # Squared norms are what span coordinates keep; the width is the original one.
            total = float(np.square(X[:, a:b]).sum()) if columns is None else columns[a:b].sum()
            square = float(total) / (n_steps * width) if n_steps else 0.0
            scale[a:b] = 1.0 / np.sqrt(square) if square > 0 else 1.0
        self.scale_ = scale
        return self

    def transform(self, X: Any) -> NDArray[np.float64]:
        check_is_fitted(self, "scale_")
        X = validate_data(self, X, dtype=np.float64, reset=False, accept_sparse="csr")
        if sparse.issparse(X):
            return sparse.csr_matrix(X @ sparse.diags(self.scale_))  # type: ignore[no-any-return]
        out: NDArray[np.float64] = X * self.scale_
        return out


def _column_squares(X: Any) -> NDArray[np.float64]:
    """Each column's sum of squares of a sparse matrix."""
    return np.asarray(X.multiply(X).sum(axis=0), np.float64).ravel()
