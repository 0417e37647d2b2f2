"""Where predictions shown in review come from: a model file (`--model`, through
`knotlog.analysis.model`, imported only then), the index's `predictions` table, or the
index's `oof_predictions` (`knotlog evaluate`'s out-of-fold predictions, shown instead of
a model's own when they exist for its feature set: a model's predictions of the steps it
was trained on are in-sample, optimistic).

The contract with `knotlog.analysis.model` (its `api.py` keeps it): `predict(model_file,
episode_file)` returns the episode's predictions as `(step, label, confidence)` triples.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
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


DEFAULT_KIND = "tsc"  # `knotlog train`'s default: the kind of a model the index names not


@dataclass(frozen=True)
class OutOfFold:
    """Out-of-fold predictions of one feature set, and what they are, in a few words."""

    predictions: dict[tuple[int, int], Prediction]
    source: str


def from_out_of_fold(con: duckdb.DuckDBPyConnection, kind: str) -> OutOfFold | None:
    """The out-of-fold predictions of feature set `kind` of the index's current steps,
    from its latest evaluation that holds them (the first outer repeat: each repeat
    predicts every step once); None when the index holds none."""
    from knotlog.analysis.learn.dataset import content_hash
    from knotlog.analysis.model.in_sample import out_of_fold_accuracy

    try:
        dataset_hash = content_hash(con)
        found = out_of_fold_accuracy(con, kind, dataset_hash)
        if found is None:
            return None
        rows = con.execute(
            "SELECT episode_id, step, predicted, confidence FROM oof_predictions "
            "WHERE feature_set = ? AND settings_hash = ? AND dataset_hash = ? AND repeat = 0",
            [kind, found.settings_hash, dataset_hash],
        ).fetchall()
    except duckdb.Error:
        return None  # an unreadable table: the predictions the review had otherwise
    source = (
        f"out-of-fold ({kind}, knotlog evaluate settings {found.settings_hash[:12]}, "
        f"repeat 1 of {found.repeats})"
    )
    shown = {(int(e), int(s)): Prediction(str(p), float(c), "out-of-fold") for e, s, p, c in rows}
    return OutOfFold(shown, source)


def trained_on(con: duckdb.DuckDBPyConnection, model_file: Path) -> tuple[str, bool]:
    """The feature kind of the model in `model_file`, and whether it was trained on the
    index's current steps (its training record's dataset hash is theirs)."""
    from knotlog.analysis.learn.dataset import content_hash
    from knotlog.analysis.model import modelfile

    model = modelfile.load(model_file)
    return model.kind, model.training.get("dataset_content_hash") == content_hash(con)


def marked(
    shown: dict[tuple[int, int], Prediction], source: str
) -> dict[tuple[int, int], Prediction]:
    """`shown` with each prediction's `source` set (what the card says it is)."""
    return {k: Prediction(p.label, p.confidence, source) for k, p in shown.items()}
