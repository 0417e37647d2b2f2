"""The labelled steps of an index as arrays: one row per step, in a fixed order, with each
chosen feature set's matrix read from the `features` table, batch by batch into a CSR
matrix (`knotlog.analysis.features.vectors`), kept sparse when mostly zeros.

Rows are ordered by (episode seed, episode path, step), so the same dataset gives the same
arrays whatever order its files were indexed in. A feature set is usable only when every
step has a vector of it computed from the episode file as indexed now, all with one
parameter hash; otherwise loading fails with a one-line error saying what to run.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
from numpy.typing import NDArray

from knotlog.analysis import feature_kinds
from knotlog.analysis.features.vectors import CsrAssembler
from knotlog.analysis.index import database
from knotlog.analysis.learn.errors import DatasetError
from knotlog.analysis.learn.matrices import SPARSE_BELOW, Values, fill
from knotlog.core.terminal import flattened


@dataclass(frozen=True)
class Block:
    """Columns [start, stop) of a feature matrix that share a unit (one histogram, the
    trajectory deltas): the SVM's scaling gives each block one factor."""

    name: str
    start: int
    stop: int
    width: int = 0  # features as computed; 0: stop - start (differs in span coordinates)

    @property
    def n_features(self) -> int:
        return self.width or self.stop - self.start


LOAD_BATCH_ROWS = 4096  # rows read from DuckDB at a time


@dataclass(frozen=True)
class FeatureMatrix:
    kind: str
    params_hash: str
    params: dict[str, Any]
    values: Values
    blocks: tuple[Block, ...]


@dataclass(frozen=True)
class Dataset:
    db_path: Path
    episode_ids: NDArray[np.int64]
    seeds: NDArray[np.int64]
    steps: NDArray[np.int32]
    labels: NDArray[np.str_]
    attempted: NDArray[np.str_]
    content_hash: str  # sha256 of the episode files' hashes, in row order
    features: dict[str, FeatureMatrix]

    @property
    def n_steps(self) -> int:
        return len(self.labels)

    def class_counts(self) -> dict[str, int]:
        names, counts = np.unique(self.labels, return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts, strict=True)}


def blocks_of(kind: str, n_features: int, params: dict[str, Any]) -> tuple[Block, ...]:
    """The unit blocks of a feature set, as its transformer's layout gives them
    (`StepFeatures.unit_blocks`: TSC one histogram block per gripper, the VFH baseline
    the VFH then the trajectory part, any other kind one block)."""
    try:
        estimator = feature_kinds.make_estimator(kind, params)
    except (KeyError, ValueError) as e:
        raise DatasetError(
            f"the index's {kind} features have parameters this knotlog cannot use "
            f"({flattened(e)}); run `knotlog features --kind {kind}` again"
        ) from e
    return tuple(Block(*block) for block in estimator.unit_blocks(kind, n_features))


def connect_read_only(db_path: Path) -> duckdb.DuckDBPyConnection:
    database.require_index(db_path)
    return database.connect(db_path, read_only=True)


# The steps' row order: a dataset's, and so its content hash's.
_STEP_ORDER = "ORDER BY e.seed, e.path, s.step"


def _content_hash(file_hashes: Iterable[str]) -> str:
    return hashlib.sha256("\n".join(file_hashes).encode()).hexdigest()


def content_hash(con: duckdb.DuckDBPyConnection) -> str:
    """The content hash `load` gives the index open on `con` (its steps' episode files'
    hashes in row order), without loading anything else."""
    rows = con.execute(
        f"SELECT e.content_hash FROM steps s JOIN episodes e USING (episode_id) {_STEP_ORDER}"
    ).fetchall()
    return _content_hash(str(r[0]) for r in rows)


def load(db_path: Path, kinds: Sequence[str]) -> Dataset:
    """The index's steps with the feature sets `kinds`; a `DatasetError` when the index
    holds no steps or a feature set is missing or stale for some of them."""
    con = connect_read_only(db_path)
    try:
        tables = {r[0] for r in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
        if not {"episodes", "steps"} <= tables:
            raise DatasetError(f"{db_path} is not a knotlog index; make one with `knotlog index`")
        rows = con.execute(
            "SELECT s.episode_id, coalesce(e.seed, -1), s.step, s.label, s.attempted, "
            f"e.content_hash FROM steps s JOIN episodes e USING (episode_id) {_STEP_ORDER}"
        ).fetchall()
        if not rows:
            raise DatasetError(f"the index {db_path} holds no steps; record and index episodes")
        keys = np.array([(r[0], r[2]) for r in rows], np.int64)
        order = {(int(e), int(s)): i for i, (e, s) in enumerate(keys)}
        digest = _content_hash(str(r[5]) for r in rows)
        features = {
            kind: _feature_matrix(con, db_path, kind, order, "features" in tables) for kind in kinds
        }
    finally:
        con.close()
    return Dataset(
        db_path=db_path,
        episode_ids=keys[:, 0].copy(),
        seeds=np.array([r[1] for r in rows], np.int64),
        steps=keys[:, 1].astype(np.int32),
        labels=np.array([r[3] for r in rows], dtype=np.str_),
        attempted=np.array([r[4] for r in rows], dtype=np.str_),
        content_hash=digest,
        features=features,
    )


def _feature_matrix(
    con: duckdb.DuckDBPyConnection,
    db_path: Path,
    kind: str,
    order: dict[tuple[int, int], int],
    has_table: bool,
) -> FeatureMatrix:
    hint = f"run `knotlog features --db {db_path} --kind {kind}`"
    if not has_table:
        raise DatasetError(f"the index {db_path} has no features; {hint}")
    columns = {
        row[0]
        for row in con.execute(
            "SELECT column_name FROM duckdb_columns() WHERE table_name = 'features'"
        ).fetchall()
    }
    if "vector_values" not in columns:
        raise DatasetError(
            f"the index {db_path} holds features of an older knotlog's layout; run "
            f"`knotlog features --db {db_path}` once to convert them"
        )
    where = (
        "FROM features f JOIN episodes e USING (episode_id) JOIN steps s USING (episode_id, step) "
        "WHERE f.kind = ? AND f.content_hash = e.content_hash"
    )
    ((count, hashes, params_json),) = con.execute(
        f"SELECT count(*), list(DISTINCT f.params_hash), any_value(f.params) {where}", [kind]
    ).fetchall()
    n = len(order)
    if count < n:
        raise DatasetError(f"{kind} features are missing for {n - count} of {n} steps; {hint}")
    if len(hashes) != 1:
        raise DatasetError(
            f"{kind} features were computed with {len(hashes)} different parameter sets; {hint}"
        )
    reader = con.sql(
        "SELECT f.episode_id, f.step, f.n_values, f.vector_indices, f.vector_values " + where,
        params=[kind],
    ).to_arrow_reader(LOAD_BATCH_ROWS)
    assembler = CsrAssembler(n)
    try:
        for batch in reader:
            rows = np.array(
                [
                    order[(e, s)]
                    for e, s in zip(
                        batch.column("episode_id").to_pylist(),
                        batch.column("step").to_pylist(),
                        strict=True,
                    )
                ],
                np.int64,
            )
            assembler.add(rows, batch)
    except ValueError as e:
        raise DatasetError(f"{kind} feature {e}; {hint}") from e
    csr = assembler.matrix()
    values: Values = csr if fill(csr) < SPARSE_BELOW else csr.toarray()
    params = json.loads(params_json)
    return FeatureMatrix(
        kind=kind,
        params_hash=str(hashes[0]),
        params=params,
        values=values,
        blocks=blocks_of(kind, int(csr.shape[1]), params),
    )
