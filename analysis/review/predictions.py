"""Where predictions shown in review come from: a model file (`--model`, through
`analysis.model`, imported only then) or the index's `predictions` table.

The contract with `analysis.model` (its `api.py` keeps it): `predict(model_file,
episode_file)` returns the episode's predictions as `(step, label, confidence)` triples.
Without that module, `--model` is one line, `--model needs analysis.model (not built yet)`.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import duckdb

from analysis.review.texts import Prediction
from recorder.exceptions import KnotlogError

MISSING_MODEL = "--model needs analysis.model (not built yet)"


def model_module() -> Any:
    """`analysis.model`, or a one-line `KnotlogError` when it does not exist."""
    try:
        module = importlib.import_module("analysis.model")
    except ModuleNotFoundError as e:
        if e.name in ("analysis.model", "analysis"):
            raise KnotlogError(MISSING_MODEL) from e
        raise KnotlogError(f"--model: cannot load analysis.model: {e}") from e
    if getattr(module, "__file__", None) is None:  # a folder without __init__.py yet
        raise KnotlogError(MISSING_MODEL)
    return module


def from_model(
    model_file: Path, episodes: Iterable[tuple[int, Path]]
) -> dict[tuple[int, int], Prediction]:
    """Predictions of the model in `model_file` for each (key, episode file)."""
    module = model_module()
    predict = getattr(module, "predict", None)
    if not callable(predict):
        raise KnotlogError("--model: analysis.model has no predict(model_file, episode_file)")
    out: dict[tuple[int, int], Prediction] = {}
    for key, path in episodes:
        try:
            triples = list(predict(model_file, path))
        except KnotlogError:
            raise
        except Exception as e:
            why = " ".join(str(e).split())
            raise KnotlogError(f"--model: {model_file}: {type(e).__name__}: {why}") from e
        for step, label, confidence in triples:
            out[(key, int(step))] = Prediction(str(label), float(confidence))
    return out


def from_index(
    con: duckdb.DuckDBPyConnection,
) -> tuple[dict[tuple[int, int], Prediction], str | None]:
    """The index's `predictions` rows (model_hash, episode_id, step, predicted, confidence)
    of one model, and a note when the table holds several models: the one with most rows
    (then the smallest hash) is shown. Empty when there is no such table."""
    names = con.execute("SELECT table_name FROM information_schema.tables").fetchall()
    if ("predictions",) not in names:  # a table or a view
        return {}, None
    try:
        models = con.execute(
            "SELECT model_hash, count(*) AS n FROM predictions GROUP BY model_hash "
            "ORDER BY n DESC, model_hash"
        ).fetchall()
        if not models:
            return {}, None
        chosen = models[0][0]
        rows = con.execute(
            "SELECT episode_id, step, predicted, confidence FROM predictions WHERE model_hash = ?",
            [chosen],
        ).fetchall()
    except duckdb.Error as e:
        why = " ".join(str(e).split())
        return {}, f"cannot read the index's predictions table ({why}); showing none"
    out = {(int(e), int(s)): Prediction(str(p), float(c)) for e, s, p, c in rows}
    note = None
    if len(models) > 1:
        note = f"the index holds predictions of {len(models)} models; showing model {chosen}"
    return out, note
