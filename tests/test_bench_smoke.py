"""`just bench` keeps working: every benchmark it runs, run here at a tiny size.

Each runs as `just bench` runs it (`python -m bench.<name>`, a new process), on the
session's small recording where it takes episode files, writing any results to a scratch
folder so that bench/results keeps the full-size figures. The figures themselves are not
checked (a few steps measure nothing); that each benchmark runs to its end and prints its
table is.
"""

from __future__ import annotations

import datetime
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from knotlog_runner import REPO

from bench import page


def just_bench_modules() -> list[str]:
    """The benchmark modules the justfile's `bench` recipe runs, in its order."""
    recipe = (REPO / "justfile").read_text().split("\nbench:\n", 1)[1].split("\n\n", 1)[0]
    return re.findall(r"-m (bench\.\w+)", recipe)


def tiny_arguments(module: str, recording: Path, scratch: Path) -> list[str]:
    """Options that shrink `module` to a few seconds (recording: three short episodes)."""
    results = ["--results", str(scratch / "results")]
    return {
        "bench.simulation": ["--steps", "1", "--max-steps", "1", "--raw-ticks", "24", *results],
        "bench.logging": ["--steps", "1", "--max-steps", "1", "--repeats", "1", *results],
        "bench.record_scaling": ["--episodes", "2", "--max-steps", "1", "--passes", "1", *results],
        "bench.index": ["--source", str(recording), "--files", "3", "--repeats", "1", *results],
        "bench.features": ["--steps", "4", "--repeats", "1", "--points", "2000"]
        + ["--source", str(recording), "--files", "2", "--cases", "1", *results],
        "bench.features_scaling": ["--source", str(recording), "--files", "2", "--kinds", "traj"]
        + ["--cpus", "1", *results],
        "bench.evaluate": ["--db", str(scratch / "no-index.duckdb"), "--synthetic"]
        + ["--large-steps", "40", *results],
        "bench.evaluate_scaling": ["--sizes", "30,40", "--libsvm-folds", "1"]
        + ["--liblinear-folds", "1", *results],
        "bench.review": ["--source", str(recording / "episode-0.mcap"), "--repeats", "1"] + results,
        "bench.guard": ["--episodes", "1", "--max-steps", "1", "--candidates", "8", *results],
        "bench.page": [*results, "--page", str(scratch / "performance.md")],
    }[module]


FIELDS = {"quantity", "value", "unit", "what", "target", "met"}
# Each benchmark's headline row in the smoke run, and whether it is held to a target
# (bench.evaluate's is in the default-dataset rows, which need a featurised index).
KEY_FIGURES = {
    "bench.simulation": ("perception + policy, share of a step", True),
    "bench.logging": ("record / simulate, wall time", True),
    "bench.record_scaling": ("Ray scaling efficiency / local workers'", True),
    "bench.index": ("index / decode, CPU time", True),
    "bench.features": ("features per step: TSC, defaults (T=10, 15x11x12)", True),
    "bench.features_scaling": ("ray, 1 CPU / local, 1 worker: steps/s", False),
    "bench.evaluate": ("large dataset: full protocol, estimated", False),
    "bench.evaluate_scaling": ("synthetic, liblinear: growth exponent, 30 to 40 steps", True),
    "bench.review": ("knotlog review FILE --save OUT", True),
    "bench.guard": ("tsc, K=8: guard / simulation time per step", True),
}

# What each benchmark prints when it has run to its end (then each but bench.page says
# where it wrote its results: "results: <path>").
LAST_WORDS = {
    "bench.simulation": "results: ",
    "bench.logging": "record / simulate",
    "bench.record_scaling": "Ray scaling efficiency",
    "bench.index": "peak memory at 3 files",
    "bench.features": "`knotlog features` on 2 recorded episodes",
    "bench.features_scaling": "ray: overhead per task",
    "bench.evaluate": "full protocol",
    "bench.evaluate_scaling": "growth exponent",
    "bench.review": "knotlog review FILE --save OUT",
    "bench.guard": "results: ",
    "bench.page": "wrote ",
}


def run_bench(module: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def full_size_results() -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (REPO / "bench" / "results").glob("*.json")}


def check_results(module: str, folder: Path) -> None:
    """`module` wrote `folder/<name>.json`, and only that: its command line (without the
    scratch folder), date, commit, machine and versions, and rows of figures, those with a
    target saying whether it was met."""
    name = module.removeprefix("bench.")
    assert [p.name for p in folder.iterdir()] == [f"{name}.json"]
    record = json.loads((folder / f"{name}.json").read_text())
    assert record.keys() == {"benchmark", "command", "date", "commit", "machine", "rows"}
    assert record["benchmark"] == name
    assert record["command"].startswith(f"python -m {module} ")
    assert "--results" not in record["command"]
    assert datetime.datetime.fromisoformat(record["date"]).tzinfo is not None
    assert record["commit"]
    machine = {"cpu", "cores", "load_average_1min", "python", "numpy", "scipy", "blas"}
    assert machine <= record["machine"].keys()
    assert record["rows"], f"{module} wrote no figures"
    for row in record["rows"]:
        assert {"quantity", "value", "unit"} <= row.keys() <= FIELDS, row
        assert isinstance(row["value"], int | float), row
        assert ("target" in row) == ("met" in row), row
        assert isinstance(row.get("met", False), bool), row
    quantity, targeted = KEY_FIGURES[module]
    (key,) = [row for row in record["rows"] if row["quantity"] == quantity]
    assert ("target" in key) == targeted, key


def test_the_smoke_run_covers_every_benchmark_of_just_bench() -> None:
    modules = just_bench_modules()
    assert modules, "no `-m bench.<name>` lines found in the justfile's bench recipe"
    assert sorted(modules) == sorted(LAST_WORDS)


# Two local Ray instances started each, and worker processes four times: over half a
# minute to over a minute on the 2-core machine, so `just test-all` runs them
# (tests/test_record_ray.py and tests/test_features_ray.py cover the Ray paths in
# `just test`).
SLOW = {"bench.record_scaling", "bench.features_scaling"}


@pytest.mark.parametrize(
    "module",
    [pytest.param(m, marks=pytest.mark.slow) if m in SLOW else m for m in sorted(LAST_WORDS)],
)
def test_each_benchmark_runs_to_its_end_at_a_tiny_size(
    module: str, recorded_one_worker: Path, tmp_path: Path
) -> None:
    before = full_size_results()
    if module == "bench.page":  # it rewrites a page from results: give it copies of both
        shutil.copyfile(REPO / "docs" / "performance.md", tmp_path / "performance.md")
        shutil.copytree(REPO / "bench" / "results", tmp_path / "results")
    done = run_bench(module, *tiny_arguments(module, recorded_one_worker, tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    assert LAST_WORDS[module] in done.stdout, done.stdout[-3000:]
    assert full_size_results() == before, "a smoke run wrote into bench/results"
    if module != "bench.page":
        check_results(module, tmp_path / "results")
    if module == "bench.simulation":
        record = json.loads((tmp_path / "results" / "simulation.json").read_text())
        assert record["command"] == (
            "python -m bench.simulation --steps 1 --max-steps 1 --raw-ticks 24"
        )
        assert record["rows"][0] == {"quantity": "steps", "value": 1, "unit": "steps"}
    if module == "bench.page":
        text = (tmp_path / "performance.md").read_text()
        assert text == (REPO / "docs" / "performance.md").read_text()


def test_the_performance_page_is_what_bench_page_makes_of_the_results() -> None:
    text = (REPO / "docs" / "performance.md").read_text()
    results = sorted((REPO / "bench" / "results").glob("*.json"))
    records = [json.loads(p.read_text()) for p in results]
    assert page.MANUAL_MARKER in text, "docs/performance.md lost bench.page's marker"
    assert page.page(records, text) == text, "docs/performance.md is stale: python -m bench.page"
    hand_written = text[text.index(page.MANUAL_MARKER) :]
    assert page.page(records, "an older page\n" + text).endswith(hand_written)
    assert page.page([], text).endswith(hand_written)
