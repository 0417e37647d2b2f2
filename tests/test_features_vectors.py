"""The `features` table's vectors: each stored sparse or dense, whichever is smaller, and
read back exactly, batch by batch, as the matrix the learners take."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa
import pytest
from learn_support import synthetic_index
from scipy import sparse

from knotlog.analysis.features import store
from knotlog.analysis.features.vectors import (
    DENSE_VECTOR_MACRO,
    FEATURES_SCHEMA,
    stored_sparse,
    vector_columns,
)
from knotlog.analysis.learn import dataset
from knotlog.analysis.learn.errors import DatasetError

N_STEPS = 24


def test_a_vector_is_stored_sparse_exactly_when_that_takes_fewer_bytes() -> None:
    assert stored_sparse(0, 10)
    assert stored_sparse(6, 10)  # 72 bytes of positions and values against 80
    assert not stored_sparse(7, 10)  # 84 against 80
    dense_row, sparse_row = np.arange(1.0, 11.0), np.zeros(10)
    sparse_row[[2, 7]] = (0.5, -3.0)
    indices, values = vector_columns([dense_row, sparse_row, np.zeros(10)])
    assert indices.to_pylist() == [None, [2, 7], []]
    assert values.to_pylist() == [dense_row.tolist(), [0.5, -3.0], []]


def rewrite_features(db: Path, X: np.ndarray[Any, Any]) -> None:
    """The index's features rows with the vectors `X` (row i the i-th step in key order),
    stored as `knotlog features` stores them."""
    con = duckdb.connect(str(db))
    keys = con.sql(
        "SELECT episode_id, step, kind, params_hash, params, content_hash, n_values "
        "FROM features ORDER BY episode_id, step"
    ).to_arrow_table()
    indices, values = vector_columns(list(X))
    rows = pa.Table.from_arrays([*keys.columns, indices, values], schema=FEATURES_SCHEMA)
    con.execute("DELETE FROM features")
    con.register("incoming", rows)
    con.execute("INSERT INTO features SELECT * FROM incoming")
    con.execute(DENSE_VECTOR_MACRO)
    con.close()


@pytest.fixture
def mostly_zeros(tmp_path: Path) -> tuple[Path, np.ndarray[Any, Any]]:
    """A synthetic TSC-sized index whose vectors are 1 % non-zero, with an all-zero step,
    a step of negative zeros and a fully dense one."""
    db = tmp_path / "index.duckdb"
    X, _ = synthetic_index(db, "tsc", n_steps=N_STEPS)
    X[np.random.default_rng(1).random(X.shape) < 0.99] = 0.0
    X[3] = 0.0
    X[4] = -0.0
    X[5] = np.linspace(1.0, 2.0, X.shape[1])
    rewrite_features(db, X)
    return db, X


def test_mostly_zero_vectors_read_back_in_small_batches_as_the_same_csr_matrix(
    mostly_zeros: tuple[Path, np.ndarray[Any, Any]], monkeypatch: pytest.MonkeyPatch
) -> None:
    db, X = mostly_zeros
    stored = duckdb.connect(str(db), read_only=True).execute(
        "SELECT count(*) FILTER (vector_indices IS NULL), count(*) FROM features"
    )
    assert stored.fetchall() == [(1, N_STEPS)]  # only the dense step is stored whole
    monkeypatch.setattr(dataset, "LOAD_BATCH_ROWS", 5)
    values = dataset.load(db, ["tsc"]).features["tsc"].values
    assert sparse.issparse(values)
    expected = sparse.csr_matrix(X)
    assert values.shape == X.shape
    for got, want in ((values.indptr, expected.indptr), (values.indices, expected.indices)):
        np.testing.assert_array_equal(got, want)
    assert values.data.tobytes() == expected.data.tobytes()


def test_dense_feature_sets_load_as_arrays_whichever_way_their_rows_are_stored(
    tmp_path: Path,
) -> None:
    db = tmp_path / "index.duckdb"
    X, _ = synthetic_index(db, "traj", n_steps=N_STEPS)  # rows inserted whole
    before = dataset.load(db, ["traj"]).features["traj"].values
    X[0, : X.shape[1] // 2] = 0.0  # half zeros: this row is stored sparse
    rewrite_features(db, X)
    after = dataset.load(db, ["traj"]).features["traj"].values
    assert isinstance(before, np.ndarray) and isinstance(after, np.ndarray)
    np.testing.assert_array_equal(after, X)
    np.testing.assert_array_equal(before[1:], X[1:])


def test_the_index_macro_dense_vector_gives_each_whole_vector(
    mostly_zeros: tuple[Path, np.ndarray[Any, Any]],
) -> None:
    db, X = mostly_zeros
    con = duckdb.connect(str(db), read_only=True)
    got = con.execute(
        "SELECT dense_vector(n_values, vector_indices, vector_values) FROM features "
        "WHERE step < 2 ORDER BY episode_id, step LIMIT 6"
    ).fetchall()
    con.close()
    np.testing.assert_array_equal(np.array([v for (v,) in got]), X[[0, 1, 4, 5, 8, 9]])


def test_an_index_of_the_old_dense_layout_is_refused_in_one_line_until_features_converts_it(
    tmp_path: Path,
) -> None:
    db = tmp_path / "index.duckdb"
    X, _ = synthetic_index(db, "vfh", n_steps=N_STEPS)
    con = duckdb.connect(str(db))
    con.execute("ALTER TABLE features DROP COLUMN vector_indices")
    con.execute("ALTER TABLE features RENAME COLUMN vector_values TO vector")
    con.close()
    with pytest.raises(DatasetError, match=r"older knotlog's layout; run `knotlog features"):
        dataset.load(db, ["vfh"])
    store.open_index(db).close()  # what `knotlog features` does first
    np.testing.assert_array_equal(dataset.load(db, ["vfh"]).features["vfh"].values, X)


def test_a_stored_vector_of_another_length_is_a_one_line_error_naming_the_command(
    mostly_zeros: tuple[Path, np.ndarray[Any, Any]],
) -> None:
    db, _ = mostly_zeros
    con = duckdb.connect(str(db))
    con.execute("UPDATE features SET n_values = n_values - 1 WHERE step = 1")
    con.close()
    with pytest.raises(DatasetError, match=r"^tsc feature vectors differ in length; run `"):
        dataset.load(db, ["tsc"])
