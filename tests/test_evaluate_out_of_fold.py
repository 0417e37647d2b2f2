"""`knotlog evaluate`'s out-of-fold predictions: one row per step, feature set and outer
repeat in the index, agreeing with the nested confusion matrices; the failure detection
computed from them as scikit-learn defines it; and docs/evaluation.md's query over the
`failure_detection` view giving report.json's numbers to the last bit."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pytest
from knotlog_runner import REPO, knotlog
from learn_support import add_features, synthetic_index
from sklearn.metrics import average_precision_score, roc_auc_score

from knotlog.analysis.evaluate.failure_detection import detection
from knotlog.analysis.evaluate.out_of_fold import OutOfFold
from knotlog.analysis.learn.svm import LinearGramSVC
from knotlog.analysis.model import ovo
from knotlog.cli import main

OPTIONS = ("--protocol", "nested", "--repeats", "2", "--permutations", "1")
PRIMITIVES = ("make_loop", "straighten", "tuck_under")
FIGURES = ("failure-roc.png", "failure-precision-recall.png", "reliability.png")


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A small featurised index of three attempted primitives, evaluated; its report.json."""
    folder = tmp_path_factory.mktemp("oof")
    db = folder / "index.duckdb"
    _, y = synthetic_index(db, "vfh", n_steps=48, seed=1, noise=3.0)
    add_features(db, "tsc", y, noise=4.0)
    con = duckdb.connect(str(db))
    con.execute(
        "UPDATE steps SET attempted = list_extract(?, 1 + (episode_id + step) % 3)",
        [list(PRIMITIVES)],
    )
    con.close()
    code = main(
        ["evaluate", "--db", str(db), "--out", str(folder / "report"), "--features",
         "tsc,vfh", *OPTIONS, "--progress", "never"]
    )  # fmt: skip
    assert code == 0
    return db, json.loads((folder / "report" / "report.json").read_text())


def rows(db: Path, sql: str) -> list[dict[str, Any]]:
    con = duckdb.connect(str(db), read_only=True)
    try:
        cursor = con.execute(sql)
        names = [d[0] for d in cursor.description]
        return [dict(zip(names, row, strict=True)) for row in cursor.fetchall()]
    finally:
        con.close()


def test_every_step_has_one_prediction_per_feature_set_and_repeat(
    evaluated: tuple[Path, dict[str, Any]],
) -> None:
    db, report = evaluated
    counts = rows(
        db,
        "SELECT feature_set, repeat, count(*) AS n, count(DISTINCT (episode_id, step)) AS steps "
        "FROM oof_predictions GROUP BY ALL ORDER BY ALL",
    )
    assert [(r["feature_set"], r["repeat"], r["n"], r["steps"]) for r in counts] == [
        (name, repeat, 48, 48) for name in ("tsc", "vfh") for repeat in (0, 1)
    ]
    assert rows(db, "SELECT count(*) AS n FROM oof_predictions o JOIN steps s "
                "USING (episode_id, step, attempted, label)")[0]["n"] == 4 * 48  # fmt: skip
    for name, nested in report["nested"].items():
        classes = nested["classes"]
        predicted = rows(
            db,
            f"SELECT label, predicted, count(*) AS n FROM oof_predictions "
            f"WHERE feature_set = '{name}' GROUP BY ALL",
        )
        confusion = np.zeros((len(classes), len(classes)), np.int64)
        for r in predicted:
            confusion[classes.index(r["label"]), classes.index(r["predicted"])] = r["n"]
        assert confusion.tolist() == nested["confusion"]  # the nested numbers' predictions
    checks = rows(
        db,
        "SELECT bool_and(correct = (label = predicted)) AS correct, "
        "bool_and(confidence BETWEEN 0 AND 1 AND p_failure BETWEEN 0 AND 1) AS probabilities, "
        "count(DISTINCT p_failure) AS distinct_p FROM oof_predictions",
    )[0]
    assert checks["correct"] and checks["probabilities"] and checks["distinct_p"] > 50


def test_the_documented_query_gives_report_jsons_failure_detection_to_the_bit(
    evaluated: tuple[Path, dict[str, Any]],
) -> None:
    db, report = evaluated
    marked = r"<!-- failure-detection-query -->\n```sql\n(.*?)```"
    queries = [
        re.findall(marked, (REPO / page).read_text(), re.S)
        for page in ("README.md", "docs/evaluation.md")
    ]
    assert len(queries[0]) == 1 and queries[0] == queries[1]  # the README's is the docs'
    answered = rows(db, queries[0][0])
    expected = report["failure_detection"]["feature_sets"]["tsc"]["by_attempted"]
    assert [r["attempted"] for r in answered] == sorted(expected) == sorted(PRIMITIVES)
    for r in answered:
        figures = expected[r["attempted"]]
        assert r["n_failures"] == figures["n_failures"]
        for column in ("recall_at_precision_80", "recall_at_precision_90", "auroc"):
            assert r[column] == figures[column], (r["attempted"], column)
    for r in rows(db, "FROM failure_detection"):  # every column, all primitives too
        sets = report["failure_detection"]["feature_sets"][r["feature_set"]]
        figures = sets["all"] if r["attempted"] is None else sets["by_attempted"][r["attempted"]]
        assert {k: r[k] for k in figures} == figures


def test_the_report_shows_the_failure_detection_with_its_figures(
    evaluated: tuple[Path, dict[str, Any]],
) -> None:
    db, _ = evaluated
    report = db.parent / "report"
    markdown = (report / "report.md").read_text()
    assert "## Failure detection (nested cross-validation, out-of-fold)" in markdown
    assert "pooled over the 2 outer repeats" in markdown
    section = markdown.split("## Failure detection")[1].split("\n## ")[0]
    assert sum(line.startswith("| VFH | ") for line in section.splitlines()) == 4
    for name in FIGURES:
        assert (report / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({name})" in markdown


def _predictions(label: list[str], p_failure: list[float], confidence: list[float]) -> OutOfFold:
    n = len(label)
    labels = np.array(label, np.str_)
    return OutOfFold(
        feature_set="tsc",
        repeat=np.zeros(n, np.int64),
        episode_id=np.arange(n, dtype=np.int64),
        step=np.zeros(n, np.int32),
        attempted=np.full(n, "make_loop", np.str_),
        label=labels,
        predicted=np.where(np.arange(n) % 3 == 0, "make_loop", labels),
        confidence=np.array(confidence),
        p_failure=np.array(p_failure),
    )


def test_auroc_and_average_precision_are_scikit_learns_with_ties() -> None:
    rng = np.random.default_rng(5)
    label = ["failure" if x else "make_loop" for x in rng.random(200) < 0.3]
    p = np.round(rng.random(200), 1).tolist()  # many ties
    got = detection(_predictions(label, p, rng.random(200).tolist()), np.arange(200))
    failed = np.array(label) == "failure"
    assert got.auroc == pytest.approx(roc_auc_score(failed, p), abs=1e-12)
    assert got.average_precision == pytest.approx(average_precision_score(failed, p), abs=1e-12)


def test_recall_at_a_precision_is_the_best_threshold_reaching_it() -> None:
    # By p_failure: F F N F N N F N; flagging the top 2: precision 1, recall 2/4; top 4:
    # 3/4 = 0.75; no threshold above the top two reaches 0.8 with more recall.
    label = ["failure", "failure", "ok", "failure", "ok", "ok", "failure", "ok"]
    p = [0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2]
    got = detection(_predictions(label, p, [0.95, 0.55, 0.5, 0.05, 1.0, 0.3, 0.2, 0.1]),
                    np.arange(8))  # fmt: skip
    assert got.recall_at_precision_80 == 0.5 and got.recall_at_precision_90 == 0.5
    assert got.n_failures == 4 and got.n_steps == 8
    none = detection(_predictions(["ok", "failure"], [0.9, 0.1], [0.5, 0.5]), np.arange(2))
    assert none.recall_at_precision_80 == 0.0 and none.auroc == 0.0
    # Calibration: predictions 0, 3 and 6 are wrong. Bins: [0.9, 1] holds 0.95 (wrong)
    # and 1.0 (right): |1 - 1.95|; [0.5, 0.6) 0.55 and 0.5, both right: |2 - 1.05|;
    # then 0.05 wrong, 0.3 right, 0.2 wrong, 0.1 right.
    gaps = [0.95, 0.95, 0.05, 0.7, 0.2, 0.9]
    assert got.calibration_error == pytest.approx(sum(gaps) / 8, abs=1e-15)


def test_predict_on_the_models_training_steps_says_in_sample_and_gives_out_of_fold_accuracy(
    evaluated: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "index.duckdb"
    shutil.copy(evaluated[0], db)
    model = tmp_path / "tsc.knotlog-model"
    assert (
        knotlog(capsys, "train", "--db", str(db), "--features", "tsc", "--out", str(model)).code
        == 0
    )
    run = knotlog(capsys, "predict", str(model), "--db", str(db))
    assert run.code == 0, run.err
    (held_out,) = rows(
        db,
        "SELECT settings_hash, count(*) FILTER (WHERE correct) AS c, count(*) AS n "
        "FROM oof_predictions WHERE feature_set = 'tsc' GROUP BY ALL",
    )
    lines = run.out.splitlines()
    steps = next(line for line in lines if line.startswith("steps "))
    assert steps.endswith("; in-sample: these are the model's training steps")
    assert (
        f"held-out   out-of-fold {100 * held_out['c'] / held_out['n']:.1f}% ({held_out['c']} "
        f"of {held_out['n']} predictions, 2 repeats of the nested cross-validation, knotlog "
        f"evaluate settings {held_out['settings_hash'][:12]})"
    ) in lines
    with duckdb.connect(str(db)) as con:
        con.execute("DROP TABLE oof_predictions CASCADE")
    run = knotlog(capsys, "predict", str(model), "--db", str(db))
    assert "held-out   none in the index; `knotlog evaluate --features tsc` stores " in run.out
    with duckdb.connect(str(db)) as con:  # another dataset: one step fewer
        con.execute("DELETE FROM steps WHERE episode_id = 0 AND step = 0")
    run = knotlog(capsys, "predict", str(model), "--db", str(db))
    assert run.code == 0, run.err
    assert "in-sample" not in run.out and "held-out" not in run.out


@pytest.mark.parametrize("n_classes", [2, 4])
def test_the_gram_svms_pairwise_decisions_are_the_values_its_vote_counts(n_classes: int) -> None:
    rng = np.random.default_rng(n_classes)
    y = np.array([f"c{i % n_classes}" for i in range(60)])
    X = rng.normal(size=(60, 5)) + (np.arange(60) % n_classes)[:, None]
    svm = LinearGramSVC(0.1).fit(X, y)
    values = svm.pairwise_decisions(X)
    assert values.shape == (60, n_classes * (n_classes - 1) // 2)
    voted = svm.classes_[ovo.winners(values, n_classes)]
    np.testing.assert_array_equal(voted, svm.predict(X))
