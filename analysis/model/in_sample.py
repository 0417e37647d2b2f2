"""Whether `knotlog predict --db` scores a model on its own training steps, and the
held-out numbers to show instead: the accuracy of the nested cross-validation's
out-of-fold predictions of the model's feature set on the same dataset, from the index's
`oof_predictions` table (`knotlog evaluate`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import duckdb

from knotlog.analysis.learn.dataset import Dataset
from knotlog.analysis.model.modelfile import Model

IN_SAMPLE = "in-sample: these are the model's training steps"


def is_training_set(model: Model, data: Dataset) -> bool:
    """Whether `data` (with the model's feature kind) is what the model was fitted on:
    the same episode files, rows, labels and feature parameters (`training_set_hash`)."""
    from knotlog.analysis.model.train import training_set_hash

    recorded = model.training.get("training_set_hash")
    return recorded is not None and recorded == training_set_hash(data, model.kind)


@dataclass(frozen=True)
class OutOfFoldAccuracy:
    """The out-of-fold predictions of one evaluation (`settings_hash`) of a feature set."""

    settings_hash: str
    correct: int
    predictions: int  # steps x outer repeats
    repeats: int

    def line(self) -> str:
        return (
            f"out-of-fold {100 * self.correct / self.predictions:.1f}% ({self.correct} of "
            f"{self.predictions} predictions, {self.repeats} repeats of the nested "
            f"cross-validation, knotlog evaluate settings {self.settings_hash[:12]})"
        )


def out_of_fold_accuracy(
    con: duckdb.DuckDBPyConnection, feature_set: str, dataset_hash: str
) -> OutOfFoldAccuracy | None:
    """The latest evaluation's out-of-fold accuracy of `feature_set` on the dataset
    `dataset_hash` (ties and evaluations without an `evaluations` row: the smallest
    settings hash), or None when the index holds none."""
    tables = {row[0] for row in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
    if "oof_predictions" not in tables:
        return None
    latest = (
        "(SELECT max(evaluated_at) FROM evaluations e WHERE e.settings_hash = o.settings_hash"
        " AND e.dataset_hash = o.dataset_hash)"
        if "evaluations" in tables
        else "NULL"
    )
    row = con.execute(
        f"SELECT settings_hash, count(*) FILTER (WHERE correct), count(*), "
        f"count(DISTINCT repeat), {latest} AS evaluated_at "
        "FROM oof_predictions o WHERE feature_set = ? AND dataset_hash = ? "
        "GROUP BY settings_hash, dataset_hash "
        "ORDER BY evaluated_at DESC NULLS LAST, settings_hash LIMIT 1",
        [feature_set, dataset_hash],
    ).fetchone()
    if row is None:
        return None
    return OutOfFoldAccuracy(str(row[0]), int(row[1]), int(row[2]), int(row[3]))


def held_out_line(db_path: Path, model: Model, dataset_hash: str) -> str:
    """What `predict --db` says beside in-sample numbers: the out-of-fold accuracy of the
    model's feature set on the same dataset, or how to get it."""
    from knotlog.analysis.learn.dataset import connect_read_only

    con = connect_read_only(db_path)
    try:
        found = out_of_fold_accuracy(con, model.kind, dataset_hash)
    finally:
        con.close()
    if found is None:
        return (
            f"none in the index; `knotlog evaluate --features {model.kind}` stores "
            "out-of-fold predictions"
        )
    return found.line()
