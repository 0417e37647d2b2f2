"""The exact fast path for linear SVMs on wide features.

A linear-kernel SVM sees its data only through dot products, and `BlockScaler` multiplies
each block by one number, so the fitted SVM and its predictions depend on each block only
through the block's Gram matrix X_b X_b^T. Replacing a block of n steps x d features
(d > n) by its n coordinates in an orthonormal basis of the span of its rows keeps every
dot product, so every decision value, exactly (up to float rounding), while a fit on 300
steps of 39,600-value shape contexts costs milliseconds instead of seconds. The basis
comes from the eigen-decomposition of the Gram matrix. Labels are never used.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.matrices import Values, dense

RELATIVE_CUTOFF = 1e-12  # eigenvalues below this share of the largest are rounding noise


def span_coordinates(
    values: Values, blocks: Sequence[Block]
) -> tuple[NDArray[np.float64], tuple[Block, ...]]:
    """`values` (an array, or a CSR matrix expanded one block at a time) with each block
    wider than the number of rows replaced by coordinates of the same dot products, and
    the new blocks."""
    n = values.shape[0]
    parts: list[NDArray[np.float64]] = []
    out: list[Block] = []
    start = 0
    for block in blocks:
        part = dense(values[:, block.start : block.stop])
        if part.shape[1] > n:
            gram = part @ part.T
            eigenvalues, eigenvectors = np.linalg.eigh(gram)
            keep = eigenvalues > RELATIVE_CUTOFF * max(float(eigenvalues[-1]), 0.0)
            if not keep.any():
                keep[-1] = True  # an all-zero block stays one zero column
            part = eigenvectors[:, keep] * np.sqrt(np.clip(eigenvalues[keep], 0.0, None))
        parts.append(part)
        out.append(Block(block.name, start, start + part.shape[1], block.n_features))
        start += part.shape[1]
    return np.ascontiguousarray(np.hstack(parts)), tuple(out)
