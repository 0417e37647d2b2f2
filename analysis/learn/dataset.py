"""The labelled steps of an index as arrays: one row per step, in a fixed order, with each
chosen feature set's matrix read from the `features` table.

Rows are ordered by (episode seed, episode path, step), so the same dataset gives the same
arrays whatever order its files were indexed in. A feature set is usable only when every
step has a vector of it computed from the episode file as indexed now, all with one
parameter hash; otherwise loading fails with a one-line error saying what to run.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
from numpy.typing import NDArray

from knotlog.analysis import feature_kinds
from knotlog.analysis.index import database
from knotlog.analysis.learn.errors import DatasetError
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


@dataclass(frozen=True)
class FeatureMatrix:
    kind: str
    params_hash: str
    params: dict[str, Any]
    values: NDArray[np.float64]  # (n_steps, n_features)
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
    if not db_path.is_file():
        raise DatasetError(f"no index at {db_path}; make one with `knotlog index`")
    return database.connect(db_path, read_only=True)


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
            "e.content_hash FROM steps s JOIN episodes e USING (episode_id) "
            "ORDER BY e.seed, e.path, s.step"
        ).fetchall()
        if not rows:
            raise DatasetError(f"the index {db_path} holds no steps; record and index episodes")
        keys = np.array([(r[0], r[2]) for r in rows], np.int64)
        order = {(int(e), int(s)): i for i, (e, s) in enumerate(keys)}
        digest = hashlib.sha256("\n".join(str(r[5]) for r in rows).encode()).hexdigest()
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
    table = con.sql(
        "SELECT f.episode_id, f.step, f.params_hash, f.params, f.vector FROM features f "
        "JOIN episodes e USING (episode_id) JOIN steps s USING (episode_id, step) "
        "WHERE f.kind = ? AND f.content_hash = e.content_hash",
        params=[kind],
    ).to_arrow_table()
    n = len(order)
    if table.num_rows < n:
        raise DatasetError(
            f"{kind} features are missing for {n - table.num_rows} of {n} steps; {hint}"
        )
    hashes = set(table.column("params_hash").to_pylist())
    if len(hashes) != 1:
        raise DatasetError(
            f"{kind} features were computed with {len(hashes)} different parameter sets; {hint}"
        )
    vectors = table.column("vector").combine_chunks()
    sizes = np.diff(vectors.offsets.to_numpy())
    if len(set(sizes.tolist())) != 1:
        raise DatasetError(f"{kind} feature vectors differ in length; {hint}")
    flat = vectors.values.to_numpy(zero_copy_only=False)
    values = np.empty((n, int(sizes[0])), np.float64)
    rows = [
        order[(int(e), int(s))]
        for e, s in zip(
            table.column("episode_id").to_pylist(), table.column("step").to_pylist(), strict=True
        )
    ]
    values[rows] = flat.reshape(n, -1)
    params = json.loads(table.column("params")[0].as_py())
    return FeatureMatrix(
        kind=kind,
        params_hash=str(hashes.pop()),
        params=params,
        values=values,
        blocks=blocks_of(kind, values.shape[1], params),
    )
