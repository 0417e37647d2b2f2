"""`knotlog evaluate` end to end on a small synthetic index: the report's files and
layout, the `evaluations` table, determinism whatever the number of workers, and
one-line errors for an index it cannot evaluate."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import duckdb
import pytest
from knotlog_runner import knotlog
from learn_support import CLASSES, add_features, synthetic_index

FAST = ("--repeats", "1", "--permutations", "1", "--progress", "never")


@pytest.fixture(scope="module")
def index(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("evaluate") / "index.duckdb"
    _, y = synthetic_index(db, "vfh", n_steps=48, seed=1)
    add_features(db, "traj", y, noise=3.0)
    add_features(db, "tsc", y, noise=6.0)
    return db


def evaluate(capsys: pytest.CaptureFixture[str], db: Path, out: Path, *extra: str) -> Any:
    return knotlog(capsys, "evaluate", "--db", str(db), "--out", str(out), *FAST, *extra)


def test_evaluate_writes_the_summary_and_table_1_first_then_the_nested_estimates(
    index: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    done = evaluate(capsys, index, tmp_path, "--features", "tsc,vfh,traj")
    assert done.code == 0, done.err
    assert "| Trial | Max Category | VFH | Trajectory Shape Context | Trajectory only |" in done.out
    assert "| LOOCV; C = 0.01 |" in done.out
    assert "tsc - vfh:" in done.out
    markdown = (tmp_path / "report.md").read_text()
    sections = [line for line in markdown.splitlines() if line.startswith("## ")]
    assert sections[:2] == ["## Summary", "## Table 1, reproduced (the paper's protocol)"]
    assert "## Nested cross-validation" in sections and "## Method" in sections
    for figure in (
        "confusion-tsc.png",
        "confusion-vfh.png",
        "learning-curve.png",
        "semi-supervised.png",
    ):
        assert (tmp_path / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({figure})" in markdown
    assert "68.4%" in markdown  # the paper's own figures beside knotlog's


def test_report_json_holds_the_issues_fields_as_fractions(
    index: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert evaluate(capsys, index, tmp_path, "--features", "vfh,traj").code == 0
    report = json.loads((tmp_path / "report.json").read_text())
    rows = report["paper_protocol"]
    assert [(r["protocol"], r["C"]) for r in rows] == [
        ("90-10", 0.1), ("90-10", 0.01), ("90-10", 0.001), ("loocv", 1.0), ("loocv", 0.01)
    ]  # fmt: skip
    for row in rows:
        assert 0.0 <= row["vfh"] <= 1.0 and 0.0 <= row["traj"] <= 1.0
        assert 0.0 < row["max_category"] <= 1.0
    assert rows[3]["n_splits"] == 48 and rows[0]["n_splits"] == 20
    for name in ("vfh", "traj"):
        nested = report["nested"][name]
        assert nested["ci_low"] <= nested["error"] <= nested["ci_high"]
        assert sum(map(sum, nested["confusion"])) == 48  # one outer repeat: each step once
        assert set(report["permutation_control"][name]) >= {"error", "max_category"}
    assert report["dataset"]["n_steps"] == 48
    assert report["dataset"]["class_counts"] == {c: 12 for c in CLASSES}


def test_the_same_seed_gives_the_same_report_and_predictions_whatever_the_workers(
    index: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    one, two, other = tmp_path / "one", tmp_path / "two", tmp_path / "other"
    predictions = []
    for out, workers in ((one, "1"), (two, "2")):
        assert evaluate(capsys, index, out, "--features", "traj", "--workers", workers).code == 0
        with duckdb.connect(str(index), read_only=True) as con:
            predictions.append(
                con.execute(
                    "FROM oof_predictions WHERE settings_hash IN (SELECT settings_hash FROM "
                    "evaluations WHERE json_extract_string(settings, '$.seed') = '0' AND "
                    "json_extract(settings, '$.feature_sets')::VARCHAR = '[\"traj\"]') "
                    "ORDER BY ALL"
                ).fetchall()
            )  # this run's: the module's other tests evaluate the same index
    assert predictions[0] == predictions[1] and len(predictions[0]) == 48  # one repeat
    assert evaluate(capsys, index, other, "--features", "traj", "--seed", "7").code == 0
    for name in ("report.md", "report.html", "confusion-traj.png"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    # report.json holds the command as given: only its --workers and --out words differ.
    reports = [json.loads((run / "report.json").read_text()) for run in (one, two)]
    commands = [report["provenance"].pop("command") for report in reports]
    assert reports[0] == reports[1]
    differ = [(a, b) for a, b in zip(*commands, strict=True) if a != b]
    assert differ == [(str(one), str(two)), ("1", "2")]  # the --out folder, --workers K
    assert (one / "report.json").read_text() != (other / "report.json").read_text()


def test_evaluations_are_stored_in_the_index_and_replaced_by_a_rerun(
    index: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for _ in range(2):
        assert evaluate(capsys, index, tmp_path, "--features", "traj", "--seed", "3").code == 0
    con = duckdb.connect(str(index), read_only=True)
    rows = con.execute(
        "SELECT section, protocol, C, feature_set, error, ci_low FROM evaluations "
        "WHERE settings LIKE '%\"seed\": 3%' ORDER BY ALL"
    ).fetchall()
    hashes = con.execute("SELECT DISTINCT dataset_hash FROM evaluations").fetchall()
    con.close()
    paper = [r for r in rows if r[0] == "paper"]
    assert len(paper) == 5 * 2  # five trials, max category and traj: not doubled by the rerun
    assert next(r for r in rows if r[0] == "nested")[5] is not None
    assert len(hashes) == 1


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ("empty", "holds no steps"),
        ("one_class", "at least two labels"),
        ("too_few", "need a label with at least 5 steps"),
        ("missing", "knotlog features --db"),
        ("no_index", "no index at"),
    ],
)
def test_an_index_it_cannot_evaluate_is_a_one_line_error(
    setup: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "index.duckdb"
    if setup == "one_class":
        synthetic_index(db, "traj", classes=("failure",), n_steps=12)
    elif setup == "too_few":  # 4 steps a label: too few for the nested 5-fold
        synthetic_index(db, "traj", classes=("failure", "straighten"), n_steps=8)
    elif setup in ("empty", "missing"):
        synthetic_index(db, "vfh", n_steps=12)
        if setup == "empty":
            con = duckdb.connect(str(db))
            con.execute("DELETE FROM steps")
            con.close()
    done = evaluate(capsys, db, tmp_path / "out", "--features", "traj")
    assert done.code == 1
    assert message in done.err and done.err.count("\n") == 1, done.err
    assert "Traceback" not in done.err
    assert not (tmp_path / "out" / "report.json").exists()


def test_bad_options_are_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for options in (
        ("--features", "tsc,sift"),
        ("--seed", "-1"),
        ("--protocol", "x"),
        ("--repeats", "0"),
    ):
        done = knotlog(capsys, "evaluate", "--db", str(tmp_path / "x.duckdb"), *options)
        assert done.code == 2 and done.err.startswith("knotlog: error:"), options
