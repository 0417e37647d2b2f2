"""A feature set's (n_steps, n_features) values as the learners take them: a CSR matrix
when fewer than `SPARSE_BELOW` of them are non-zero (CSR's 12 bytes per non-zero value,
float64 and int32 position, then take less than the 8 of every cell), else a dense array;
and the dense views the exact paths need, whole or a block of rows at a time."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

Values: TypeAlias = "NDArray[np.float64] | sparse.csr_matrix"
SPARSE_BELOW = 0.5
DENSE_ROWS = 1024  # rows expanded at a time by `dense_rows`


def fill(values: Values) -> float:
    """The share of `values`' cells that are non-zero."""
    size = values.shape[0] * values.shape[1]
    matrix: Any = values
    nonzero = matrix.count_nonzero() if sparse.issparse(matrix) else np.count_nonzero(matrix)
    return int(nonzero) / size if size else 1.0


def dense(values: Values) -> NDArray[np.float64]:
    """`values` as one dense array (the exact LIBSVM path's input)."""
    if not sparse.issparse(values):
        return np.asarray(values, np.float64)
    matrix: Any = values
    return np.asarray(matrix.toarray(), np.float64)


def dense_rows(values: Values, *, rows: int = DENSE_ROWS) -> Iterator[NDArray[np.float64]]:
    """`values` as dense arrays of at most `rows` rows each, in order: a CSR matrix is
    expanded one block at a time, so its dense copy never exists whole."""
    for start in range(0, values.shape[0], rows):
        yield dense(values[start : start + rows])
