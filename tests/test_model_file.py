"""Model files: `knotlog train` writes one that predicts exactly what the fitted
scikit-learn pipeline predicts, deterministically and atomically; loading refuses pickles
without running them, and a damaged, foreign or wrong-version file is one line; `predict
--db` writes the `predictions` table. These tests use a small synthetic index (the
tables `dataset.load` reads, random features); `test_model_episodes.py` uses recordings."""

from __future__ import annotations

import json
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pytest
from knotlog_runner import knotlog
from learn_support import CLASSES, synthetic_index, trained_model

from knotlog.analysis import feature_kinds
from knotlog.analysis.learn.dataset import blocks_of
from knotlog.analysis.model import ModelFileError, modelfile, ovo
from knotlog.analysis.model.modelfile import Model
from knotlog.analysis.model.prediction import PREDICTIONS_DDL, classify, predict_index
from knotlog.analysis.model.train import Trained, train
from knotlog.core.errors import KnotlogError


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Trained, Path]:
    return trained_model(tmp_path_factory.mktemp("model"))


def test_a_loaded_model_predicts_exactly_what_the_fitted_pipeline_predicts(
    trained: tuple[Path, Trained, Path],
) -> None:
    _, result, path = trained
    model = modelfile.load(path)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(400, model.n_features)) * np.where(
        np.arange(model.n_features) < model.n_features // 2, 40.0, 1.0
    )
    predicted, confidence = classify(model, X)
    expected = result.pipeline.predict(X)
    assert [model.classes[i] for i in predicted] == expected.tolist()
    assert len(set(expected.tolist())) > 1
    assert np.all((confidence > 0) & (confidence < 1))
    # Some of these points are tied in the vote: LIBSVM's tie-breaking is compared too.
    values = ovo.decisions(X * model.scale, model.coef, model.intercept)
    votes = ovo.votes(values, len(model.classes))
    assert np.sum(np.sum(votes == votes.max(axis=1, keepdims=True), axis=1) > 1) > 0
    # The decision values are LIBSVM's (scikit-learn's ovo shape), to rounding.
    pipe = result.pipeline.set_params(svm__decision_function_shape="ovo")
    np.testing.assert_allclose(values, pipe.decision_function(X), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("classes", [("failure", "straighten"), CLASSES[:3]])
def test_a_round_trip_gives_identical_labels_for_two_and_three_classes(
    tmp_path: Path, classes: tuple[str, ...]
) -> None:
    db = tmp_path / "index.duckdb"
    X, _ = synthetic_index(db, "traj", classes, n_steps=40, seed=len(classes))
    result = train(db, "traj", C=1.0)
    modelfile.save(result.model, tmp_path / "m.knotlog-model")
    model = modelfile.load(tmp_path / "m.knotlog-model")
    assert model.C == 1.0 and model.selection == {"method": "given"}
    test = X + np.random.default_rng(2).normal(size=X.shape) * 3
    for data in (X, test):
        predicted, _ = classify(model, data)
        assert [model.classes[i] for i in predicted] == result.pipeline.predict(data).tolist()


def test_ties_in_the_vote_go_to_the_first_class_as_in_libsvm() -> None:
    # Three classes, each pair split: every class gets one vote; LIBSVM picks class 0.
    values = np.array([[1.0, -1.0, 1.0], [0.0, 0.0, 0.0]])  # pairs (0,1), (0,2), (1,2)
    np.testing.assert_array_equal(ovo.votes(values, 3), [[1, 1, 1], [0, 1, 2]])
    np.testing.assert_array_equal(ovo.winners(values, 3), [0, 2])  # 0 votes for j


def test_platt_sigmoids_match_scikit_learns_platt_fit() -> None:
    from sklearn.calibration import _sigmoid_calibration

    rng = np.random.default_rng(3)
    f = rng.normal(size=300)
    positive = (f + 0.8 * rng.normal(size=300)) > 0
    a, b = ovo.sigmoid_train(f, positive)
    ref_a, ref_b = _sigmoid_calibration(f, positive.astype(int))
    assert a == pytest.approx(ref_a, abs=1e-5) and b == pytest.approx(ref_b, abs=1e-5)
    probabilities = ovo.probabilities(rng.normal(size=(20, 6)), rng.normal(size=(6, 2)))
    np.testing.assert_allclose(probabilities.sum(axis=1), 1.0, atol=1e-9)


def test_the_model_file_records_how_it_was_made(trained: tuple[Path, Trained, Path]) -> None:
    _, result, path = trained
    with zipfile.ZipFile(path) as archive:
        assert sorted(archive.namelist()) == sorted(f"{m}.npy" for m in modelfile.MEMBERS)
    header = modelfile.load(path).header()
    assert header["format"] == "knotlog-model" and header["format_version"] == 1
    assert header["kind"] == "vfh" and header["n_features"] == 370
    assert header["params_hash"] == feature_kinds.params_hash("vfh", header["params"])
    assert header["classes"] == list(CLASSES)
    assert [(b["start"], b["stop"]) for b in header["blocks"]] == [(0, 308), (308, 370)]
    assert header["selection"]["method"] == "cross-validation"
    assert header["C"] in header["selection"]["grid"]
    assert header["training"]["n_steps"] == 72
    assert len(header["training"]["training_set_hash"]) == 64
    assert {"knotlog", "numpy", "scikit-learn", "python"} <= set(header["versions"])
    assert header["calibration"]["method"] == "platt"
    np.testing.assert_array_equal(modelfile.load(path).scale, result.pipeline["scale"].scale_)
    assert len(blocks_of("vfh", 370, header["params"])) == 2


def test_saving_is_deterministic_and_leaves_no_temporary_file(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    _, result, path = trained
    again = tmp_path / "again.knotlog-model"
    digest = modelfile.save(result.model, again)
    assert again.read_bytes() == path.read_bytes()
    assert modelfile.load(again).sha256 == digest
    assert os.listdir(tmp_path) == ["again.knotlog-model"]


# -- crafted and damaged files --------------------------------------------------------------


def members(path: Path) -> dict[str, np.ndarray[Any, Any]]:
    with np.load(path, allow_pickle=False) as archive:
        return {name: archive[name] for name in archive.files}


def write_npz(path: Path, arrays: dict[str, Any]) -> Path:
    np.savez(path, **arrays)  # allows object arrays (pickles), unlike the model writer
    Path(f"{path}.npz").replace(path)
    return path


def header_of(arrays: dict[str, Any]) -> dict[str, Any]:
    return dict(json.loads(bytes(arrays["header"]).decode()))


def with_header(arrays: dict[str, Any], **changes: Any) -> dict[str, Any]:
    header = {**header_of(arrays), **changes}
    return {**arrays, "header": np.frombuffer(json.dumps(header).encode(), np.uint8)}


class MakesMarker:
    """Unpickling this creates the marker file: what a malicious model file would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (Path.touch, (self.marker,))


def test_loading_a_pickled_object_array_cannot_run_code(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    arrays = members(trained[2])
    evil = np.empty(1, dtype=object)
    marker = tmp_path / "marker"
    evil[0] = MakesMarker(marker)
    crafted = write_npz(tmp_path / "evil.knotlog-model", {**arrays, "coef": evil})
    with pytest.raises(ModelFileError, match="Python objects"):
        modelfile.load(crafted)
    assert not marker.exists()
    # The file is a real exploit: numpy with pickles allowed does run it.
    with np.load(crafted, allow_pickle=True) as archive:
        archive["coef"]
    assert marker.exists()


def test_a_pickle_file_is_not_a_model_and_is_not_unpickled(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    crafted = tmp_path / "model.knotlog-model"
    crafted.write_bytes(pickle.dumps(MakesMarker(marker)))
    with pytest.raises(ModelFileError, match="not a knotlog model file"):
        modelfile.load(crafted)
    assert not marker.exists()


@pytest.mark.parametrize("keep", [0.999, 0.5, 0.05, 30])
def test_a_truncated_model_file_is_a_one_line_error(
    trained: tuple[Path, Trained, Path], tmp_path: Path, keep: float
) -> None:
    data = trained[2].read_bytes()
    cut = tmp_path / "cut.knotlog-model"
    cut.write_bytes(data[: int(keep * len(data)) if keep < 1 else int(keep)])
    with pytest.raises(ModelFileError, match="damaged model file") as error:
        modelfile.load(cut)
    assert "\n" not in str(error.value) and str(cut) in str(error.value)


def test_a_flipped_byte_is_caught(trained: tuple[Path, Trained, Path], tmp_path: Path) -> None:
    data = bytearray(trained[2].read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside the deflated coefficients: the zip CRC catches it
    damaged = tmp_path / "damaged.knotlog-model"
    damaged.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="damaged"):
        modelfile.load(damaged)


def test_another_format_version_is_refused(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    arrays = with_header(members(trained[2]), format_version=2)
    path = write_npz(tmp_path / "v2.knotlog-model", arrays)
    with pytest.raises(ModelFileError, match="format version 2; this knotlog reads version 1"):
        modelfile.load(path)


@pytest.mark.parametrize(
    ("member", "change", "why"),
    [
        ("coef", lambda a: a[:, :-1], "coef is <f8"),
        ("coef", lambda a: a.astype(np.float32), "coef is <f4"),
        ("intercept", lambda a: a[:-1], "intercept is"),
        ("platt", lambda a: a.T, "platt is"),
        ("scale", lambda a: a.reshape(1, -1), "scale is"),
        ("scale", lambda a: -a, "scale holds values that are not positive"),
        ("coef", lambda a: np.where(a == a.max(), np.nan, a), "coef holds values that are not"),
        ("header", lambda a: a[:-1], "header is not JSON"),
    ],
)
def test_wrong_arrays_are_refused_in_one_line(
    trained: tuple[Path, Trained, Path], tmp_path: Path, member: str, change: Any, why: str
) -> None:
    arrays = members(trained[2])
    arrays[member] = change(arrays[member])
    path = write_npz(tmp_path / "bad.knotlog-model", arrays)
    with pytest.raises(ModelFileError, match=why) as error:
        modelfile.load(path)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(
    ("changes", "why"),
    [
        ({"classes": ["b", "a", "c", "d"]}, "classes must be at least two distinct labels, sorted"),
        ({"classes": CLASSES[:3]}, r"coef is <f8 \(6, 370\), expected <f8 \(3, 370\)"),
        ({"kind": "sift"}, "unknown feature kind 'sift'"),
        ({"C": -1.0}, "C is -1.0"),
        ({"C": "0.1"}, "header field 'C' is str"),
        ({"params_hash": "0" * 64}, "params_hash does not match the params"),
        ({"n_features": 371}, r"scale is <f8 \(370,\), expected <f8 \(371,\)"),
        ({"blocks": [{"name": "vfh", "start": 0, "stop": 300}]}, "blocks do not tile"),
        ({"versions": {"knotlog": 1}}, "versions are not all text"),
        ({"format": "other"}, "not a knotlog model file"),
    ],
)
def test_inconsistent_header_fields_are_refused(
    trained: tuple[Path, Trained, Path], tmp_path: Path, changes: dict[str, Any], why: str
) -> None:
    path = write_npz(tmp_path / "bad.knotlog-model", with_header(members(trained[2]), **changes))
    with pytest.raises(ModelFileError, match=why):
        modelfile.load(path)


def test_extra_or_missing_members_are_refused(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    arrays = members(trained[2])
    extra = write_npz(tmp_path / "extra.knotlog-model", {**arrays, "more": np.zeros(2)})
    with pytest.raises(ModelFileError, match="members"):
        modelfile.load(extra)
    del arrays["platt"]
    missing = write_npz(tmp_path / "missing.knotlog-model", arrays)
    with pytest.raises(ModelFileError, match="members"):
        modelfile.load(missing)


def test_predict_reports_bad_model_files_as_one_line_and_exit_1(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, trained: tuple[Path, Trained, Path]
) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not a model\n")
    empty = tmp_path / "empty.knotlog-model"
    empty.write_bytes(b"")
    cut = tmp_path / "cut.knotlog-model"
    cut.write_bytes(trained[2].read_bytes()[:1000])
    for path in (text, empty, cut, tmp_path / "absent.knotlog-model"):
        run = knotlog(capsys, "predict", str(path), "--db", str(trained[0]))
        assert run.code == 1, run.err
        assert run.err.startswith(f"knotlog: {path}: ") and run.err.count("\n") == 1, run.err
        assert "Traceback" not in run.err and run.out == ""


# -- the commands on the synthetic index ----------------------------------------------------


def test_train_writes_the_default_model_file_next_to_the_index(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = tmp_path / "index.duckdb"
    synthetic_index(db, "traj", n_steps=40)
    run = knotlog(capsys, "train", "--db", str(db), "--features", "traj")
    assert run.code == 0, run.err
    path = tmp_path / "model-traj.knotlog-model"
    assert f"model      {path}" in run.out
    assert "chosen by stratified 5-fold cross-validation" in run.out
    assert modelfile.load(path).kind == "traj"


def test_train_refuses_an_index_without_the_features(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    db = tmp_path / "index.duckdb"
    synthetic_index(db, "traj", n_steps=40)
    run = knotlog(capsys, "train", "--db", str(db), "--features", "tsc")
    assert run.code == 1 and run.err.count("\n") == 1
    assert "knotlog features --db" in run.err and "--kind tsc" in run.err
    bad = knotlog(capsys, "train", "--db", str(db), "--C", "0")
    assert bad.code == 2 and "expected auto or a number in [1e-07, 1000]" in bad.err


def test_predict_db_writes_the_predictions_table_replacing_its_own_rows(
    capsys: pytest.CaptureFixture[str], trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    db = tmp_path / "index.duckdb"
    db.write_bytes(trained[0].read_bytes())
    model_path = trained[2]
    model = modelfile.load(model_path)
    con = duckdb.connect(str(db))
    con.execute(PREDICTIONS_DDL)
    con.execute("INSERT INTO predictions VALUES ('other', 0, 0, 'failure', 0.5)")
    con.execute(f"INSERT INTO predictions VALUES ('{model.sha256}', 99, 0, 'stale', 0.5)")
    con.close()
    for _ in range(2):
        run = knotlog(capsys, "predict", str(model_path), "--db", str(db))
        assert run.code == 0, run.err
    assert "72 predictions of model" in run.out and "(73 rows in predictions)" in run.out
    con = duckdb.connect(str(db), read_only=True)
    got = con.execute(
        "SELECT episode_id, step, predicted, confidence FROM predictions WHERE model_hash = ? "
        "ORDER BY episode_id, step",
        [model.sha256],
    ).fetchall()
    others = con.execute("SELECT count(*) FROM predictions WHERE model_hash = 'other'").fetchone()
    con.close()
    expected = predict_index(model, db).steps
    assert got == [(p.episode_id, p.step, p.predicted, p.confidence) for p in expected]
    assert others == (1,)
    assert "episode-0.mcap" in run.out.splitlines()[2]  # the table names episode files


def test_predict_refuses_features_of_other_parameters_in_one_line(
    capsys: pytest.CaptureFixture[str], trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    db = tmp_path / "index.duckdb"
    db.write_bytes(trained[0].read_bytes())
    estimator = feature_kinds.make_estimators(["vfh"], {"vfh": {"n_deltas": 5}})["vfh"]
    con = duckdb.connect(str(db))
    con.execute(
        "UPDATE features SET params_hash = ?, params = ?",
        [feature_kinds.estimator_hash("vfh", estimator), feature_kinds.params_json(estimator)],
    )
    con.close()
    run = knotlog(capsys, "predict", str(trained[2]), "--db", str(db))
    assert run.code == 1 and run.err.count("\n") == 1 and "Traceback" not in run.err
    assert "the index's vfh features were computed with other parameters" in run.err
    assert f"run `knotlog features --db {db} --kind vfh`" in run.err


def test_a_model_is_validated_before_it_is_written(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    model = trained[1].model
    broken = Model(**{**model.__dict__, "intercept": model.intercept[:-1]})
    with pytest.raises(KnotlogError):
        modelfile.save(broken, tmp_path / "broken.knotlog-model")
    assert not list(tmp_path.iterdir())
