"""`just bench` keeps working: every benchmark it runs, run here at a tiny size.

Each runs as `just bench` runs it (`python -m bench.<name>`, a new process), on the
session's small recording where it takes episode files, writing any results to a scratch
folder so that bench/results keeps the full-size figures. The figures themselves are not
checked (a few steps measure nothing); that each benchmark runs to its end and prints its
table is.
"""

from __future__ import annotations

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
        "bench.logging": ["--steps", "1", "--max-steps", "1", "--repeats", "1"],
        "bench.index": ["--source", str(recording), "--files", "3", "--repeats", "1"],
        "bench.features": ["--steps", "4", "--repeats", "1", "--points", "2000"]
        + ["--source", str(recording), "--files", "2", "--cases", "1"],
        "bench.evaluate": ["--db", str(scratch / "no-index.duckdb"), "--synthetic"]
        + ["--large-steps", "40"],
        "bench.review": ["--source", str(recording / "episode-0.mcap"), "--repeats", "1"],
        "bench.page": [*results, "--page", str(scratch / "performance.md")],
    }[module]


# What each benchmark prints when it has run to its end.
LAST_WORDS = {
    "bench.simulation": "results: ",
    "bench.logging": "record / simulate",
    "bench.index": "peak memory at 3 files",
    "bench.features": "`knotlog features` on 2 recorded episodes",
    "bench.evaluate": "full protocol",
    "bench.review": "knotlog review FILE --save OUT",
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


def test_the_smoke_run_covers_every_benchmark_of_just_bench() -> None:
    modules = just_bench_modules()
    assert modules, "no `-m bench.<name>` lines found in the justfile's bench recipe"
    assert sorted(modules) == sorted(LAST_WORDS)


@pytest.mark.parametrize("module", sorted(LAST_WORDS))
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
    if module == "bench.simulation":
        record = json.loads((tmp_path / "results" / "simulation.json").read_text())
        assert record["command"] == (
            "python -m bench.simulation --steps 1 --max-steps 1 --raw-ticks 24"
        )
        assert {"cpu", "cores", "python", "numpy"} <= record["machine"].keys()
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
