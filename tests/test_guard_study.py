"""`knotlog guard-study` at a tiny size with a made model, and its statistics on
numbers worked out by hand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from guard_support import save_model, synthetic_model
from knotlog_runner import knotlog

from knotlog.guard.study_stats import paired_difference, paired_ratio, reliability, wilson

TINY = ("--episodes", "2", "--max-steps", "2", "--seed", "4", "--progress", "never")


def test_wilsons_interval_matches_the_textbook_and_holds_the_rate() -> None:
    i = wilson(8, 20)  # Agresti and Coull's example: 0.4, [0.219, 0.613]
    assert i.estimate == 0.4
    assert (round(i.low, 3), round(i.high, 3)) == (0.219, 0.613)
    assert wilson(0, 10).low == 0.0 and 0 < wilson(0, 10).high < 0.35
    assert math.isnan(wilson(0, 0).estimate)


def test_the_paired_ratio_of_a_run_with_itself_is_one_and_twice_the_knots_two() -> None:
    rng = np.random.default_rng(1)
    base = (rng.random(200) < 0.3).astype(float)
    same = paired_ratio(base, base)
    assert (same.estimate, same.low, same.high) == (1.0, 1.0, 1.0)
    more = np.maximum(base, (rng.random(200) < 0.3).astype(float))
    r = paired_ratio(more, base)
    assert r.low < r.estimate < r.high and r.estimate == more.sum() / base.sum()
    d = paired_difference(more, base)
    assert d.low <= d.estimate <= d.high and d.low > 0  # more never has fewer knots
    assert math.isnan(paired_ratio(base, np.zeros(200)).estimate)


def test_a_reliability_table_of_calibrated_probabilities_has_a_small_error() -> None:
    rng = np.random.default_rng(2)
    p = rng.random(20000)
    calibrated = reliability(p, rng.random(20000) < p)
    overconfident = reliability(p, rng.random(20000) < 0.5)
    assert calibrated.calibration_error < 0.02
    assert overconfident.calibration_error > 0.2
    assert sum(b.n for b in calibrated.bins) == 20000


def test_a_tiny_study_reports_every_model_and_k_and_records_nothing_twice(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    model = save_model(synthetic_model("traj"), tmp_path / "traj.knotlog-model")
    out = tmp_path / "study"
    args = ("guard-study", "--model", str(model), "--candidates", "1,2", "--out", str(out))
    run = knotlog(capsys, *args, *TINY)
    assert run.code == 0, run.err
    report = json.loads((out / "report.json").read_text())
    rows = [(r["kind"], r["candidates"], r["run"], r["episodes"]) for r in report["rows"]]
    assert rows == [("traj", 1, "unguarded", 2), ("traj", 2, "traj-k2", 2)]
    assert (out / "report.md").read_text().startswith("# Guard study")
    assert (out / "guard-study.png").stat().st_size > 0
    timing = json.loads((out / "traj-k2" / "timing.json").read_text())
    again = knotlog(capsys, *args, *TINY)
    assert again.code == 0
    assert "0 steps recorded now" in again.out
    assert json.loads((out / "traj-k2" / "timing.json").read_text()) == timing
    rerun = json.loads((out / "report.json").read_text())["rows"]
    for row in (*rerun, *report["rows"]):
        row.pop("wall_s_per_step")  # measured: the one figure a re-run does not repeat
    assert rerun == report["rows"]


def test_a_study_on_a_base_seed_the_model_was_trained_on_is_refused_in_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    model = save_model(synthetic_model("traj"), tmp_path / "traj.knotlog-model")
    run = knotlog(capsys, "guard-study", "--model", str(model), "--out", str(tmp_path / "s"),
                  "--episodes", "2", "--seed", "9")  # fmt: skip
    assert run.code == 1 and run.err.count("\n") == 1
    assert "was trained on episodes of base seed 9" in run.err
    twin = save_model(synthetic_model("traj", seed=3), tmp_path / "twin.knotlog-model")
    run = knotlog(capsys, "guard-study", "--model", str(model), "--model", str(twin),
                  "--out", str(tmp_path / "s"), *TINY)  # fmt: skip
    assert run.code == 1 and "are both traj models" in run.err
    assert not (tmp_path / "s").exists()
