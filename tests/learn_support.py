"""A small synthetic index for the learning tests: only the tables `dataset.load` reads,
with noisy class clusters as features."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa

from knotlog.analysis import feature_kinds
from knotlog.analysis.features.vectors import FEATURES_DDL
from knotlog.analysis.index import tables
from knotlog.analysis.model import modelfile
from knotlog.analysis.model.train import Trained, train

CLASSES = ("failure", "make_loop", "open_loop", "straighten")


def synthetic_index(
    db: Path,
    kind: str,
    classes: tuple[str, ...] = CLASSES,
    n_steps: int = 72,
    seed: int = 0,
    *,
    noise: float = 1.5,
) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """An index holding only what training reads (episodes, steps, features of `kind`
    with the transformer's default parameters): class clusters of `noise` (as
    `add_features`). (X, y) back."""
    rng = np.random.default_rng(seed)
    y = np.array([classes[i % len(classes)] for i in rng.permutation(n_steps)])
    con = duckdb.connect(str(db))
    for table in (tables.EPISODES, tables.STEPS, tables.TRAJECTORIES):
        con.execute(table.ddl())
    con.execute(FEATURES_DDL)
    episodes = [
        {"episode_id": e, "path": f"episode-{e}.mcap", "seed": e, "content_hash": f"hash{e}"}
        for e in range(n_steps // PER_EPISODE)
    ]
    steps = [
        {"episode_id": e, "step": s, "label": str(y[i]), "attempted": "straighten"}
        for i, (e, s) in enumerate(_keys(n_steps))
    ]
    _insert(con, tables.EPISODES, episodes)
    _insert(con, tables.STEPS, steps)
    con.close()
    return add_features(db, kind, y, classes, seed=seed, noise=noise), y


PER_EPISODE = 4
_ZERO = {pa.types.is_integer: 0, pa.types.is_floating: 0.0, pa.types.is_boolean: False}


def _insert(
    con: duckdb.DuckDBPyConnection, table: tables.Table, rows: list[dict[str, Any]]
) -> None:
    """Rows of the index's own `table` (its DDL and Arrow schema from the code) holding the
    given columns; every other column its type's zero (the learning code reads none)."""

    def zero(kind: pa.DataType) -> object:
        return next((v for test, v in _ZERO.items() if test(kind)), "")

    full = [{f.name: row.get(f.name, zero(f.type)) for f in table.schema} for row in rows]
    con.register("incoming", pa.Table.from_pylist(full, schema=table.schema))
    con.execute(f"INSERT INTO {table.name} SELECT * FROM incoming")
    con.unregister("incoming")


def _keys(n_steps: int) -> list[tuple[int, int]]:
    return [(i // PER_EPISODE, i % PER_EPISODE) for i in range(n_steps)]


def add_features(
    db: Path,
    kind: str,
    y: np.ndarray[Any, Any],
    classes: tuple[str, ...] = CLASSES,
    *,
    seed: int = 0,
    noise: float = 1.5,
) -> np.ndarray[Any, Any]:
    """Features of `kind` for the steps of `synthetic_index`, labelled `y`: class centres
    plus `noise`; the first half of the columns in another unit. X back."""
    rng = np.random.default_rng([seed, len(kind)])
    estimator = feature_kinds.make_estimators([kind])[kind]
    n_features = int(estimator.n_features_out_)
    centres = rng.normal(size=(len(classes), n_features))
    X = centres[[classes.index(c) for c in y]] + noise * rng.normal(size=(len(y), n_features))
    X[:, : n_features // 2] *= 40.0  # blocks of different units
    params = (feature_kinds.estimator_hash(kind, estimator), feature_kinds.params_json(estimator))
    con = duckdb.connect(str(db))
    con.executemany(
        "INSERT INTO features (episode_id, step, kind, params_hash, params, content_hash, "
        "n_values, vector_values) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",  # dense rows
        [
            [e, s, kind, *params, f"hash{e}", n_features, X[i].tolist()]
            for i, (e, s) in enumerate(_keys(len(y)))
        ],
    )
    con.close()
    return X


def trained_model(folder: Path) -> tuple[Path, Trained, Path]:
    """A 4-class VFH-sized model (two blocks), C chosen by cross-validation, trained on a
    synthetic index in `folder` and saved there: (index, training, model file)."""
    db = folder / "index.duckdb"
    synthetic_index(db, "vfh")
    result = train(db, "vfh")
    path = folder / "model.knotlog-model"
    modelfile.save(result.model, path)
    return db, result, path
