"""The index's `evaluations` table: one row per reported number, keyed by the dataset's
content hash and the settings' hash, so evaluations of different datasets or settings can
be compared in SQL; and its `oof_predictions` table, one row per step, feature set and
outer repeat of the nested cross-validation, under the same keys. Rows of the same
dataset and settings are replaced, not added, in both tables at once, and the views over
`oof_predictions` (`knotlog.analysis.index.views.EVALUATION_VIEWS`) made with them."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, fields
from functools import partial
from pathlib import Path

import duckdb
import pyarrow as pa

from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.index import database, views

# The columns written for each row: (name, Arrow type, DuckDB type), in the table's order;
# `evaluated_at` follows, filled by DuckDB.
_COLUMNS = (
    ("dataset_hash", pa.string(), "VARCHAR NOT NULL"),
    ("settings_hash", pa.string(), "VARCHAR NOT NULL"),
    ("settings", pa.string(), "VARCHAR NOT NULL"),
    ("n_steps", pa.int32(), "INTEGER NOT NULL"),
    ("section", pa.string(), "VARCHAR NOT NULL"),
    ("protocol", pa.string(), "VARCHAR"),
    ("C", pa.float64(), "DOUBLE"),
    ("feature_set", pa.string(), "VARCHAR NOT NULL"),
    ("params_hash", pa.string(), "VARCHAR"),
    ("error", pa.float64(), "DOUBLE NOT NULL"),
    ("ci_low", pa.float64(), "DOUBLE"),
    ("ci_high", pa.float64(), "DOUBLE"),
    ("max_category", pa.float64(), "DOUBLE"),
)
DDL = (
    "CREATE TABLE IF NOT EXISTS evaluations ("
    + ", ".join(f"{name} {sql}" for name, _, sql in _COLUMNS)
    + ", evaluated_at TIMESTAMPTZ NOT NULL DEFAULT now())"
)
ARROW_SCHEMA = pa.schema([(name, kind) for name, kind, _ in _COLUMNS])

_OOF_COLUMNS = (
    ("settings_hash", pa.string(), "VARCHAR NOT NULL"),
    ("dataset_hash", pa.string(), "VARCHAR NOT NULL"),
    ("feature_set", pa.string(), "VARCHAR NOT NULL"),
    ("repeat", pa.int32(), "INTEGER NOT NULL"),
    ("episode_id", pa.int64(), "BIGINT NOT NULL"),
    ("step", pa.int32(), "INTEGER NOT NULL"),
    ("attempted", pa.string(), "VARCHAR NOT NULL"),
    ("label", pa.string(), "VARCHAR NOT NULL"),
    ("predicted", pa.string(), "VARCHAR NOT NULL"),
    ("correct", pa.bool_(), "BOOLEAN NOT NULL"),
    ("confidence", pa.float64(), "DOUBLE NOT NULL"),
    ("p_failure", pa.float64(), "DOUBLE NOT NULL"),
)
OOF_DDL = (
    "CREATE TABLE IF NOT EXISTS oof_predictions ("
    + ", ".join(f"{name} {sql}" for name, _, sql in _OOF_COLUMNS)
    + ")"
)
OOF_SCHEMA = pa.schema([(name, kind) for name, kind, _ in _OOF_COLUMNS])


@dataclass(frozen=True)
class EvaluationRow:
    """One reported number, in the table's column order (`evaluated_at` is the default)."""

    dataset_hash: str
    settings_hash: str
    settings: str  # the settings as JSON
    n_steps: int
    section: str  # paper, nested or permutation_control
    protocol: str | None  # 90-10, leave-one-out or nested
    C: float | None
    feature_set: str
    params_hash: str | None  # the feature set's parameters; None for the max category
    error: float
    ci_low: float | None
    ci_high: float | None
    max_category: float


assert ARROW_SCHEMA.names == [f.name for f in fields(EvaluationRow)]


def settings_hash(result: Evaluation) -> str:
    text = json.dumps(result.settings.as_json(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def rows(result: Evaluation) -> list[EvaluationRow]:
    """Every number of `result` that the table holds: the paper's rows (with the max
    category as a feature set of its own), the nested errors, the permutation control."""
    row = partial(
        EvaluationRow,
        result.dataset_hash,
        settings_hash(result),
        json.dumps(result.settings.as_json(), sort_keys=True),
        result.n_steps,
    )
    params = {name: f["params_hash"] for name, f in result.feature_params.items()}
    out: list[EvaluationRow] = []
    for p in result.paper:
        for name, error in [("max_category", p.max_category), *p.errors.items()]:
            out.append(
                row(
                    section="paper",
                    protocol=p.protocol,
                    C=p.C,
                    feature_set=name,  # the max category first, as a feature set of its own
                    params_hash=None if name == "max_category" else params[name],
                    error=error,
                    ci_low=None,
                    ci_high=None,
                    max_category=p.max_category,
                )
            )
    out.extend(
        row(
            section="nested",
            protocol="nested",
            C=None,
            feature_set=name,
            params_hash=params[name],
            error=r.error,
            ci_low=r.ci_low,
            ci_high=r.ci_high,
            max_category=r.max_category,
        )
        for name, r in result.nested.items()
    )
    out.extend(
        row(
            section="permutation_control",
            protocol="nested",
            C=None,
            feature_set=name,
            params_hash=params[name],
            error=c.error,
            ci_low=None,
            ci_high=None,
            max_category=c.max_category,
        )
        for name, c in result.permutation.items()
    )
    return out


def oof_rows(result: Evaluation) -> pa.Table:
    """The `oof_predictions` rows of `result`: by feature set, repeat, episode_id, step."""
    keys = {"settings_hash": settings_hash(result), "dataset_hash": result.dataset_hash}
    parts = []
    for name, oof in result.out_of_fold.items():
        n = len(oof.repeat)
        columns = {
            **{key: [value] * n for key, value in keys.items()},
            "feature_set": [name] * n,
            "repeat": oof.repeat,
            "episode_id": oof.episode_id,
            "step": oof.step,
            "attempted": oof.attempted.tolist(),
            "label": oof.label.tolist(),
            "predicted": oof.predicted.tolist(),
            "correct": oof.right,
            "confidence": oof.confidence,
            "p_failure": oof.p_failure,
        }
        parts.append(pa.table(columns, schema=OOF_SCHEMA))
    return pa.concat_tables(parts) if parts else OOF_SCHEMA.empty_table()


def write(result: Evaluation, db_path: Path) -> int:
    """Replace this dataset's and settings' rows of `evaluations` and `oof_predictions`,
    in one transaction; the number of `evaluations` rows written."""
    new = rows(result)
    table = pa.Table.from_pylist([asdict(r) for r in new], schema=ARROW_SCHEMA)
    same = "dataset_hash = ? AND settings_hash = ?"
    keys = [result.dataset_hash, settings_hash(result)]
    con = database.connect(db_path)
    try:
        con.execute(DDL)
        con.execute(OOF_DDL)
        database.replace_tables(
            con,
            [
                database.Replacement("evaluations", table, same, keys),
                database.Replacement("oof_predictions", oof_rows(result), same, keys),
            ],
            then=views.create_statements(views.EVALUATION_VIEWS),
        )
    except duckdb.Error as e:
        raise database.write_failed(db_path, e) from e
    finally:
        con.close()
    return len(new)
