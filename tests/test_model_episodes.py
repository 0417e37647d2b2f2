"""`knotlog predict` on recorded episodes: a file that is not indexed gets its features
computed with the model's own parameters and the same predictions as `predict --db`;
features of other parameters in the index are one line saying what to run; the API
`predict_episode_file` gives the same. Uses the session's small recording (three
episodes of two steps)."""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import FrozenInstanceError
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pytest
from index_support import copy_episodes
from knotlog_runner import knotlog

from knotlog.analysis import feature_kinds
from knotlog.analysis.model import (
    ModelFileError,
    Prediction,
    modelfile,
    predict,
    predict_episode_file,
)
from knotlog.analysis.model.episode import episode_features, read_episode, transformer
from knotlog.cli import main

TSC_T = 2  # a small shape context keeps the features fast


def rows(db: Path, sql: str, params: list[Any] | None = None) -> list[tuple[Any, ...]]:
    con = duckdb.connect(str(db), read_only=True)
    try:
        return con.execute(sql, params or []).fetchall()
    finally:
        con.close()


@pytest.fixture(scope="module")
def setup(
    recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, Path, list[Path]]:
    """(index, model, copies of the episode files in a folder that is not indexed)."""
    base = tmp_path_factory.mktemp("model-episodes")
    logs = base / "logs"
    copy_episodes(recorded_one_worker, logs)
    db = logs / "index.duckdb"
    assert main(["index", str(logs), "--progress", "never"]) == 0
    assert main(["features", "--db", str(db), "--kind", "tsc", "--param", f"tsc.T={TSC_T}"]) == 0
    model = base / "model.knotlog-model"
    assert main(["train", "--db", str(db), "--out", str(model)]) == 0
    elsewhere = base / "elsewhere"
    elsewhere.mkdir()
    files = [Path(shutil.copy(p, elsewhere)) for p in sorted(logs.glob("*.mcap"))]
    return db, model, files


def test_the_model_has_the_index_features_parameters(setup: tuple[Path, Path, list[Path]]) -> None:
    db, model_path, _ = setup
    model = modelfile.load(model_path)
    ((params_hash, params),) = rows(db, "SELECT DISTINCT params_hash, params FROM features")
    assert model.params_hash == params_hash and model.params == json.loads(params)
    assert model.params["T"] == TSC_T and model.n_features == 2 * TSC_T * 15 * 11 * 12
    assert model.selection["method"] == "cross-validation"
    assert len(model.classes) >= 2


def test_an_episode_files_features_are_the_index_features(
    setup: tuple[Path, Path, list[Path]],
) -> None:
    db, model_path, files = setup
    model = modelfile.load(model_path)
    estimator = transformer(model)
    for path in files:
        episode = read_episode(path)
        X = episode_features(episode, model.kind, estimator)
        stored = rows(
            db,
            "SELECT dense_vector(f.n_values, f.vector_indices, f.vector_values) "
            "FROM features f JOIN episodes e USING (episode_id) "
            "WHERE e.path = ? ORDER BY f.step",
            [path.name],
        )
        np.testing.assert_array_equal(X, np.array([v for (v,) in stored]))
        np.testing.assert_array_equal(estimator.transform(episode.samples()), X)
        labels = rows(
            db,
            "SELECT s.label FROM steps s JOIN episodes e USING (episode_id) "
            "WHERE e.path = ? ORDER BY s.step",
            [path.name],
        )
        assert list(episode.labels) == [label for (label,) in labels]


def test_predicting_a_file_that_is_not_indexed_agrees_with_predict_db(
    capsys: pytest.CaptureFixture[str], setup: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    db, model_path, files = setup
    copy = tmp_path / "index.duckdb"
    copy.write_bytes(db.read_bytes())
    indexed = knotlog(capsys, "predict", str(model_path), "--db", str(copy))
    assert indexed.code == 0, indexed.err
    sha = modelfile.load(model_path).sha256
    from_db = rows(
        copy,
        "SELECT e.path, p.step, p.predicted, p.confidence FROM predictions p "
        "JOIN episodes e USING (episode_id) WHERE p.model_hash = ? ORDER BY 1, 2",
        [sha],
    )
    assert len(from_db) == rows(copy, "SELECT count(*) FROM steps")[0][0]
    run = knotlog(capsys, "predict", str(model_path), *map(str, files), "--format", "json")
    assert run.code == 0, run.err
    from_files = sorted(
        (Path(r["episode"]).name, r["step"], r["predicted"]) for r in json.loads(run.out)
    )
    assert from_files == [(p, s, label) for p, s, label, _ in from_db]
    api = sorted(
        (path.name, step, p.label, p.confidence)
        for path in files
        for step, p in predict_episode_file(model_path, path).items()
    )
    assert api == from_db  # confidences too, exactly


def test_predict_episode_file_gives_frozen_predictions_by_step(
    setup: tuple[Path, Path, list[Path]],
) -> None:
    _, model_path, files = setup
    found = predict_episode_file(model_path, files[0])
    assert sorted(found) == list(read_episode(files[0]).steps)
    first = next(iter(found.values()))
    assert isinstance(first, Prediction) and 0 < first.confidence < 1
    with pytest.raises(FrozenInstanceError):
        first.label = "x"  # type: ignore[misc]
    # The (step, label, confidence) form `knotlog review` asks for.
    assert predict(model_path, files[0]) == [
        (s, p.label, p.confidence) for s, p in sorted(found.items())
    ]


def test_features_of_other_parameters_in_the_index_are_one_line_saying_what_to_run(
    capsys: pytest.CaptureFixture[str], setup: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    db, model_path, _ = setup
    logs = tmp_path / "logs"
    shutil.copytree(db.parent, logs)
    copy = logs / "index.duckdb"
    done = knotlog(capsys, "features", "--db", str(copy), "--kind", "tsc", "--param", "tsc.T=3")
    assert done.code == 0, done.err
    run = knotlog(capsys, "predict", str(model_path), "--db", str(copy))
    assert run.code == 1 and run.out == "" and "Traceback" not in run.err
    assert run.err.count("\n") == 1, run.err
    assert "the index's tsc features were computed with other parameters" in run.err
    assert f"knotlog features --db {copy} --kind tsc --param tsc.T={TSC_T}`" in run.err
    assert "predictions" not in {t for (t,) in rows(copy, "SELECT table_name FROM duckdb_tables()")}


def test_a_model_whose_parameters_this_knotlog_cannot_use_is_one_line(
    capsys: pytest.CaptureFixture[str], setup: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    _, model_path, files = setup
    model = modelfile.load(model_path)
    params = {**model.params, "T": 0}
    odd = modelfile.Model(
        **{
            **model.__dict__,
            "params": params,
            "params_hash": feature_kinds.params_hash("tsc", params),
        }
    )
    path = tmp_path / "odd.knotlog-model"
    with pytest.raises(ModelFileError, match="tsc parameters: T must be an integer in"):
        modelfile.save(odd, path)  # never written by knotlog, but a file can say anything
    path.write_bytes(modelfile.to_bytes(odd))
    run = knotlog(capsys, "predict", str(path), str(files[0]))
    assert run.code == 1 and run.err.count("\n") == 1 and "Traceback" not in run.err
    assert run.err.startswith(f"knotlog: {path}: invalid model file: tsc parameters: T must be")


def test_an_unreadable_episode_file_or_both_sources_are_refused(
    capsys: pytest.CaptureFixture[str], setup: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    db, model_path, files = setup
    text = tmp_path / "episode-9.mcap"
    text.write_text("not an episode\n")
    run = knotlog(capsys, "predict", str(model_path), str(text))
    assert run.code == 1 and run.err.startswith(f"knotlog: {text}: ") and run.err.count("\n") == 1
    missing = knotlog(capsys, "predict", str(model_path), str(tmp_path / "gone.mcap"))
    assert missing.code == 1 and "no such episode file" in missing.err
    both = knotlog(capsys, "predict", str(model_path), str(files[0]), "--db", str(db))
    assert both.code == 2 and "not both" in both.err


def test_a_truncated_episode_is_classified_to_its_last_complete_step_with_reviews_warning(
    capsys: pytest.CaptureFixture[str], setup: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    _, model_path, files = setup
    longest = max(files, key=lambda p: p.stat().st_size)
    data = longest.read_bytes()
    cut = tmp_path / longest.name
    cut.write_bytes(data[: len(data) * 3 // 4])
    run = knotlog(capsys, "predict", str(model_path), str(cut), "--format", "json")
    assert run.code == 0, run.err
    (line,) = run.err.splitlines()[:1]
    assert line.startswith(f"knotlog: warning: {cut.name}: truncated after step ")
    review = knotlog(capsys, "review", str(cut), "--save", str(tmp_path / "cut.rrd"))
    assert review.code == 0, review.err
    assert line == review.err.splitlines()[0].replace(" showing ", " classifying ")
    n_steps = int(line.split(" classifying ")[1].split()[0])
    assert len(json.loads(run.out)) == n_steps >= 1


def test_an_episode_whose_name_is_not_utf8_is_classified_and_shown_escaped(
    capsys: pytest.CaptureFixture[str], setup: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    _, model_path, files = setup
    odd = tmp_path / os.fsdecode(b"episode-\xff.mcap")
    shutil.copyfile(files[0], odd)
    run = knotlog(capsys, "predict", str(model_path), str(odd))
    assert run.code == 0 and run.err == "", run.err
    shown = [line for line in run.out.splitlines() if line.startswith(str(tmp_path))]
    assert shown and all(line.startswith(f"{tmp_path}/episode-\\xff.mcap ") for line in shown)
