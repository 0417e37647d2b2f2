"""How the index's `features` table holds a vector: the table's layout, each row's vector
stored sparse or dense (whichever takes fewer bytes), and reading a kind's rows back as
one CSR matrix, batch by batch, without a dense copy.

A row holds `n_values` (the vector's length), `vector_values` and `vector_indices`:
`vector_indices` NULL means `vector_values` is the whole vector; otherwise it lists, in
ascending order from 0, the positions of the vector's non-zero values, `vector_values`
those values. A row is stored sparse when its int32 positions and float64 values take
fewer bytes than the float64 vector (fewer than two thirds of its values non-zero): the
shape-context histograms (about 1 % non-zero) shrink some 60 times, the trajectory
deltas stay dense. Values are stored exactly; a zero's sign is not kept (-0.0 reads 0.0).
The index's macro `dense_vector(n_values, vector_indices, vector_values)` gives the
whole vector in SQL.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray
from scipy import sparse

FEATURES_SCHEMA = pa.schema(
    [
        pa.field("episode_id", pa.int64()),
        pa.field("step", pa.int32()),
        pa.field("kind", pa.string()),
        pa.field("params_hash", pa.string()),
        pa.field("params", pa.string()),
        pa.field("content_hash", pa.string()),
        pa.field("n_values", pa.int32()),
        pa.field("vector_indices", pa.list_(pa.int32())),
        pa.field("vector_values", pa.list_(pa.float64())),
    ]
)
FEATURES_DDL = (
    "CREATE TABLE IF NOT EXISTS features (episode_id BIGINT NOT NULL, step INTEGER NOT NULL, "
    "kind VARCHAR NOT NULL, params_hash VARCHAR NOT NULL, params VARCHAR NOT NULL, "
    "content_hash VARCHAR NOT NULL, n_values INTEGER NOT NULL, vector_indices INTEGER[], "
    "vector_values DOUBLE[] NOT NULL)"
)
DENSE_VECTOR_MACRO = (
    "CREATE OR REPLACE MACRO dense_vector(n_values, vector_indices, vector_values) AS "
    "CASE WHEN vector_indices IS NULL THEN vector_values ELSE list_transform(range(n_values), "
    "lambda i: coalesce(vector_values[list_position(vector_indices, i::INTEGER)], 0.0)) END"
)
# knotlog 0.x before the sparse layout: one dense `vector DOUBLE[]` column. Its rows are
# valid dense rows of this layout once the column is renamed and the positions added.
OLD_LAYOUT_UPGRADE = (
    "ALTER TABLE features RENAME COLUMN vector TO vector_values",
    "ALTER TABLE features ADD COLUMN vector_indices INTEGER[]",
)
INDEX_BYTES, VALUE_BYTES = 4, 8


def stored_sparse(n_nonzero: int, n_values: int) -> bool:
    """Whether a vector of `n_values` values, `n_nonzero` of them non-zero, is stored
    sparse: when its positions and values take fewer bytes than the whole vector."""
    return n_nonzero * (INDEX_BYTES + VALUE_BYTES) < n_values * VALUE_BYTES


def vector_columns(vectors: Sequence[NDArray[np.float64]]) -> tuple[pa.Array, pa.Array]:
    """The `vector_indices` and `vector_values` columns of `vectors`, one row each."""
    positions: list[NDArray[np.int32] | None] = []
    stored: list[NDArray[np.float64]] = []
    for vector in vectors:
        nonzero = np.flatnonzero(vector).astype(np.int32)
        if stored_sparse(len(nonzero), len(vector)):
            positions.append(nonzero)
            stored.append(vector[nonzero])
        else:
            positions.append(None)
            stored.append(vector)
    is_dense = np.array([p is None for p in positions], np.bool_)
    sizes = [0 if p is None else len(p) for p in positions]
    indices = pa.ListArray.from_arrays(
        pa.array(_offsets(sizes)),
        pa.array(_concatenate([p for p in positions if p is not None], np.int32), pa.int32()),
        mask=pa.array(is_dense),
    )
    values = pa.ListArray.from_arrays(
        pa.array(_offsets([len(v) for v in stored])),
        pa.array(_concatenate(stored, np.float64), pa.float64()),
    )
    return indices, values


def _offsets(sizes: Sequence[int]) -> NDArray[np.int32]:
    return np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)]).astype(np.int32)


def _concatenate(parts: Sequence[NDArray[np.generic]], dtype: type) -> NDArray[np.generic]:
    return np.concatenate(parts).astype(dtype, copy=False) if parts else np.zeros(0, dtype)


@dataclass(frozen=True)
class _BatchEntries:
    """A batch's non-zero values: its rows' matrix rows, their entry counts, and the
    entries' positions and values, row after row."""

    rows: NDArray[np.int64]
    per_row: NDArray[np.int64]
    positions: NDArray[np.int32]
    values: NDArray[np.float64]


@dataclass
class CsrAssembler:
    """A kind's rows read batch by batch (`add`), placed at their dataset rows (`rows`
    maps a batch's episode and step to one) into an (n_rows, n_values) CSR matrix."""

    n_rows: int
    n_values: int | None = None
    _batches: list[_BatchEntries] = field(default_factory=list)

    def add(self, rows: NDArray[np.int64], batch: pa.RecordBatch) -> None:
        """Add `batch` (columns `n_values`, `vector_indices`, `vector_values`), whose
        i-th row is the matrix's row `rows[i]`; a `ValueError` for a vector of another
        length or a position outside it."""
        lengths = batch.column("n_values").to_numpy()
        if not len(lengths):
            return
        if self.n_values is None:
            self.n_values = int(lengths[0])
        n_values = self.n_values
        indices_col = batch.column("vector_indices")
        values_col = batch.column("vector_values")
        values = pc.list_flatten(values_col).to_numpy(zero_copy_only=False)
        sizes = pc.list_value_length(values_col).to_numpy(zero_copy_only=False).astype(np.int64)
        dense = indices_col.is_null().to_numpy(zero_copy_only=False)
        starts = np.concatenate([[0], np.cumsum(sizes)])
        # A dense row's positions count from its start; a sparse row's are stored.
        positions = (np.arange(len(values)) - np.repeat(starts[:-1], sizes)).astype(np.int32)
        in_sparse_row = np.repeat(~dense, sizes)
        stored = pc.list_flatten(indices_col).to_numpy(zero_copy_only=False)
        wrong_length = np.any(lengths != n_values) or np.any(sizes[dense] != n_values)
        if wrong_length or len(stored) != int(in_sparse_row.sum()):
            raise ValueError("vectors differ in length")
        positions[in_sparse_row] = stored
        if len(positions) and (positions.min() < 0 or positions.max() >= n_values):
            raise ValueError("vectors hold a position outside their length")
        keep = values != 0.0  # a dense row's zeros are no entries of the CSR matrix
        kept = np.concatenate([[0], np.cumsum(keep)])
        per_row = kept[starts[1:]] - kept[starts[:-1]]
        self._batches.append(_BatchEntries(rows, per_row, positions[keep], values[keep]))

    def matrix(self) -> sparse.csr_matrix:
        """The rows added, in matrix row order (rows never added are empty)."""
        counts = np.zeros(self.n_rows, np.int64)
        for batch in self._batches:
            counts[batch.rows] = batch.per_row
        indptr = np.concatenate([[0], np.cumsum(counts)])
        indices = np.empty(int(indptr[-1]), np.int32)
        data = np.empty(int(indptr[-1]), np.float64)
        for batch in self._batches:
            # Each batch row's entries go to its matrix row's slot, in order.
            first = np.concatenate([[0], np.cumsum(batch.per_row)[:-1]])
            where = np.repeat(indptr[batch.rows] - first, batch.per_row)
            where += np.arange(len(batch.values))
            indices[where] = batch.positions
            data[where] = batch.values
        shape = (self.n_rows, self.n_values or 0)
        return sparse.csr_matrix((data, indices, indptr), shape=shape)
