"""Where predictions shown in review come from: a model file (`--model`, through
`knotlog.analysis.model`, imported only then) or the index's `predictions` table.

The contract with `knotlog.analysis.model` (its `api.py` keeps it): `predict(model_file,
episode_file)` returns the episode's predictions as `(step, label, confidence)` triples.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import duckdb

from knotlog.analysis.review.texts import Prediction
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened


def from_model(
    model_file: Path, episodes: Iterable[tuple[int, Path]]
) -> dict[tuple[int, int], Prediction]:
    """Predictions of the model in `model_file` for each (key, episode file)."""
    from knotlog.analysis import model  # scikit-learn loads only when --model is given

    out: dict[tuple[int, int], Prediction] = {}
    for key, path in episodes:
        try:
            triples = list(model.predict(model_file, path))
        except KnotlogError:
            raise
        except Exception as e:
            why = flattened(e)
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
        why = flattened(e)
        return {}, f"cannot read the index's predictions table ({why}); showing none"
    out = {(int(e), int(s)): Prediction(str(p), float(c)) for e, s, p, c in rows}
    note = None
    if len(models) > 1:
        note = f"the index holds predictions of {len(models)} models; showing model {chosen}"
    return out, note
