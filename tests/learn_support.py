"""A small synthetic index for the learning tests: only the tables `dataset.load` reads,
with noisy class clusters as features."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import duckdb
import numpy as np

from knotlog.analysis import feature_kinds
from knotlog.analysis.features import store
from knotlog.analysis.model import modelfile
from knotlog.analysis.model.train import Trained, train

CLASSES = ("failure", "make_loop", "open_loop", "straighten")


def synthetic_index(
    db: Path, kind: str, classes: tuple[str, ...] = CLASSES, n_steps: int = 72, seed: int = 0
) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """An index holding only what training reads (episodes, steps, features of `kind`
    with the transformer's default parameters): noisy class clusters. (X, y) back."""
    rng = np.random.default_rng(seed)
    y = np.array([classes[i % len(classes)] for i in rng.permutation(n_steps)])
    con = duckdb.connect(str(db))
    con.execute(
        "CREATE TABLE episodes (episode_id BIGINT, path VARCHAR, seed BIGINT, content_hash VARCHAR)"
    )
    con.execute(
        "CREATE TABLE steps (episode_id BIGINT, step INTEGER, label VARCHAR, attempted VARCHAR)"
    )
    con.execute("CREATE TABLE trajectories (episode_id BIGINT, step INTEGER)")
    con.execute(store.FEATURES_DDL)
    for e in range(n_steps // PER_EPISODE):
        con.execute(
            "INSERT INTO episodes VALUES (?, ?, ?, ?)", [e, f"episode-{e}.mcap", e, f"hash{e}"]
        )
    con.executemany(
        "INSERT INTO steps VALUES (?, ?, ?, ?)",
        [[e, s, str(y[i]), "straighten"] for i, (e, s) in enumerate(_keys(n_steps))],
    )
    con.close()
    return add_features(db, kind, y, classes, seed=seed), y


PER_EPISODE = 4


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
        "INSERT INTO features VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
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
