"""Classifying steps with a model file: from the index's features (`--db`) or from
episode files, whose features are computed with the model's own transformer parameters.

The label is LIBSVM's one-vs-one vote computed from the stored weights (`knotlog.analysis.model
.ovo`), the same as the fitted scikit-learn pipeline's `predict`. The confidence is the
Platt-calibrated, pairwise-coupled probability of the predicted label.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.learn.matrices import Values
from knotlog.analysis.model import ovo
from knotlog.analysis.model.errors import ModelMismatchError
from knotlog.analysis.model.modelfile import Model
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened


@dataclass(frozen=True)
class StepPrediction:
    episode: str  # the episode file (as the index stores it, or as given)
    episode_id: int | None  # in the index; None for a file read directly
    step: int
    label: str | None  # the true label, when known
    predicted: str
    confidence: float


def classify(model: Model, X: Values) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Each row's predicted class index and the confidence in it."""
    if X.ndim != 2 or X.shape[1] != model.n_features:
        raise ModelMismatchError(
            f"the model takes {model.n_features} {model.kind} values per step, "
            f"got {X.shape[-1] if X.ndim else 0}"
        )
    values = ovo.decisions(X, model.coef, model.intercept, scale=model.scale)
    predicted = ovo.winners(values, len(model.classes))
    probabilities = ovo.probabilities(values, model.platt)
    confidence = probabilities[np.arange(len(predicted)), predicted]
    return predicted, confidence


def _labels(model: Model, X: Values) -> tuple[list[str], list[float]]:
    predicted, confidence = classify(model, X)
    return [model.classes[i] for i in predicted.tolist()], [float(c) for c in confidence]


def param_flags(kind: str, params: dict[str, Any]) -> str:
    """The `knotlog features` options that give a transformer these parameters."""
    from knotlog.analysis import feature_kinds

    defaults = json.loads(feature_kinds.params_json(feature_kinds.make_estimators([kind])[kind]))
    flags = [
        f"--param {kind}.{name}={json.dumps(value, separators=(',', ':'))}"
        for name, value in sorted(params.items())
        if defaults.get(name) != value
    ]
    return " ".join(flags)


def _features_hint(model: Model, db_path: Path) -> str:
    flags = param_flags(model.kind, model.params)
    options = f" {flags}" if flags else ""
    return f"run `knotlog features --db {db_path} --kind {model.kind}{options}`"


# -- the index ----------------------------------------------------------------------------


@dataclass(frozen=True)
class IndexPredictions:
    """`predict_index`'s answer: the steps, and whether they are the model's training
    steps (`in_sample.is_training_set`), of the dataset `dataset_hash`."""

    steps: list[StepPrediction]
    in_sample: bool
    dataset_hash: str


def predict_index(model: Model, db_path: Path) -> IndexPredictions:
    """Every indexed step, classified from the index's features of the model's kind."""
    from knotlog.analysis.learn import dataset
    from knotlog.analysis.learn.errors import DatasetError
    from knotlog.analysis.model.in_sample import is_training_set

    try:
        data = dataset.load(db_path, [model.kind])
    except DatasetError as e:
        text = str(e)
        if "knotlog features" in text:
            raise ModelMismatchError(
                f"{text.split('; run', maxsplit=1)[0]}; {_features_hint(model, db_path)}"
            ) from e
        raise
    matrix = data.features[model.kind]
    if matrix.params_hash != model.params_hash:
        raise ModelMismatchError(
            f"the index's {model.kind} features were computed with other parameters "
            f"(hash {matrix.params_hash[:12]}) than the model's (hash "
            f"{model.params_hash[:12]}); {_features_hint(model, db_path)}"
        )
    paths = _episode_paths(db_path)
    labels, confidence = _labels(model, matrix.values)
    steps = [
        StepPrediction(paths.get(int(e), str(e)), int(e), int(s), str(t), p, c)
        for e, s, t, p, c in zip(
            data.episode_ids, data.steps, data.labels, labels, confidence, strict=True
        )
    ]
    return IndexPredictions(steps, is_training_set(model, data), data.content_hash)


def _episode_paths(db_path: Path) -> dict[int, str]:
    from knotlog.analysis.learn.dataset import connect_read_only

    con = connect_read_only(db_path)
    try:
        rows = con.execute("SELECT episode_id, path FROM episodes").fetchall()
        return {int(i): str(p) for i, p in rows}
    finally:
        con.close()


PREDICTIONS_DDL = (
    "CREATE TABLE IF NOT EXISTS predictions (model_hash VARCHAR NOT NULL, "
    "episode_id BIGINT NOT NULL, step INTEGER NOT NULL, predicted VARCHAR NOT NULL, "
    "confidence DOUBLE NOT NULL)"
)


def write_predictions(db_path: Path, model_hash: str, rows: Sequence[StepPrediction]) -> int:
    """Replace the `predictions` rows of this model with `rows`, in one transaction; the
    table's row count after."""
    import duckdb
    import pyarrow as pa

    from knotlog.analysis.features.store import open_index
    from knotlog.analysis.index import database

    table = pa.table(
        {
            "model_hash": pa.array([model_hash] * len(rows), pa.string()),
            "episode_id": pa.array([r.episode_id for r in rows], pa.int64()),
            "step": pa.array([r.step for r in rows], pa.int32()),
            "predicted": pa.array([r.predicted for r in rows], pa.string()),
            "confidence": pa.array([r.confidence for r in rows], pa.float64()),
        }
    )
    con = open_index(db_path)
    try:
        con.execute(PREDICTIONS_DDL)
        database.replace_rows(
            con, "predictions", table, delete_where="model_hash = ?", parameters=[model_hash]
        )
        (n,) = con.execute("SELECT count(*) FROM predictions").fetchone() or (0,)
    except duckdb.Error as e:
        raise KnotlogError(f"cannot write predictions to {db_path}: {flattened(e)}") from e
    finally:
        con.close()
    return int(n)


# -- episode files --------------------------------------------------------------------------


def predict_file(
    model: Model, path: Path, *, warn: Callable[[str], None] = lambda line: None
) -> list[StepPrediction]:
    """Every step of an episode file, its features computed from the file with the model's
    transformer parameters (the file need not be indexed); a file cut short is classified
    up to its last complete step, and `warn` told what was lost."""
    from knotlog.analysis.model.episode import episode_features, read_episode, transformer

    estimator = transformer(model)
    episode = read_episode(path)
    if episode.loss:
        warn(episode.loss)
    X = episode_features(episode, model.kind, estimator)
    labels, confidence = _labels(model, X)
    return [
        StepPrediction(str(path), None, s, t, p, c)
        for s, t, p, c in zip(episode.steps, episode.labels, labels, confidence, strict=True)
    ]
