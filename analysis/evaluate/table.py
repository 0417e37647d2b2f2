"""The index's `evaluations` table: one row per reported number, keyed by the dataset's
content hash and the settings' hash, so evaluations of different datasets or settings can
be compared in SQL. Rows of the same dataset and settings are replaced, not added."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import duckdb

from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.index import database
from knotlog.analysis.learn.errors import DatasetError

DDL = (
    "CREATE TABLE IF NOT EXISTS evaluations (dataset_hash VARCHAR NOT NULL, "
    "settings_hash VARCHAR NOT NULL, settings VARCHAR NOT NULL, n_steps INTEGER NOT NULL, "
    "section VARCHAR NOT NULL, protocol VARCHAR, C DOUBLE, feature_set VARCHAR NOT NULL, "
    "params_hash VARCHAR, error DOUBLE NOT NULL, ci_low DOUBLE, ci_high DOUBLE, "
    "max_category DOUBLE, evaluated_at TIMESTAMPTZ NOT NULL DEFAULT now())"
)
COLUMNS = (
    "dataset_hash, settings_hash, settings, n_steps, section, protocol, C, feature_set, "
    "params_hash, error, ci_low, ci_high, max_category"
)


def settings_hash(result: Evaluation) -> str:
    text = json.dumps(result.settings.as_json(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def rows(result: Evaluation) -> list[tuple[Any, ...]]:
    key = (
        result.dataset_hash,
        settings_hash(result),
        json.dumps(result.settings.as_json(), sort_keys=True),
        result.n_steps,
    )
    params = {name: f["params_hash"] for name, f in result.feature_params.items()}
    out: list[tuple[Any, ...]] = []
    for row in result.paper:
        out.append(
            (
                *key,
                "paper",
                row.protocol,
                row.C,
                "max_category",
                None,
                row.max_category,
                None,
                None,
                row.max_category,
            )
        )
        for name, error in row.errors.items():
            out.append(
                (
                    *key,
                    "paper",
                    row.protocol,
                    row.C,
                    name,
                    params[name],
                    error,
                    None,
                    None,
                    row.max_category,
                )
            )
    for name, r in result.nested.items():
        out.append(
            (
                *key,
                "nested",
                "nested",
                None,
                name,
                params[name],
                r.error,
                r.ci_low,
                r.ci_high,
                r.max_category,
            )
        )
    for name, c in result.permutation.items():
        out.append(
            (
                *key,
                "permutation_control",
                "nested",
                None,
                name,
                params[name],
                c.error,
                None,
                None,
                c.max_category,
            )
        )
    return out


def write(result: Evaluation, db_path: Path) -> int:
    """Replace this dataset's and settings' rows; the number of rows written."""
    new = rows(result)
    try:
        con = duckdb.connect(database.database_name(db_path))
    except duckdb.Error as e:
        why = " ".join(str(e).split())
        if "lock" in why.lower():
            why = "it is in use by another process"
        raise DatasetError(f"cannot write the evaluations table to {db_path}: {why}") from e
    try:
        con.execute(DDL)
        with database.transaction(con):
            con.execute(
                "DELETE FROM evaluations WHERE dataset_hash = ? AND settings_hash = ?",
                [new[0][0], new[0][1]] if new else ["", ""],
            )
            if new:
                marks = ", ".join("?" * 13)
                con.executemany(f"INSERT INTO evaluations ({COLUMNS}) VALUES ({marks})", new)
    except duckdb.Error as e:
        raise database.write_failed(db_path, e) from e
    finally:
        con.close()
    return len(new)
