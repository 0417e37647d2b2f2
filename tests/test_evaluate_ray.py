"""`knotlog evaluate --ray`: the folds and the curves' points fitted as tasks of a local
Ray instance (in a loopback-only network namespace) give the report that `--workers 1`
gives, byte for byte, figures and curves too; without `--ray`, nothing imports Ray."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from knotlog_runner import REPO, knotlog
from learn_support import synthetic_index

from tests.ray_support import LoopbackNamespace

# VFH: a feature set the curves are drawn for (settings.curve_sets).
OPTIONS = ("--features", "vfh", "--repeats", "1", "--permutations", "1", "--progress", "never")
# `knotlog ARGS`, saying on stderr which function each batch of Ray tasks ran, and how many.
COUNTING_TASKS = """
import sys
from knotlog.analysis.evaluate import ray_folds
from knotlog.cli import main

run_tasks = ray_folds.run_tasks

def counted(fn, shared, inputs, **options):
    print(f"tasks {fn.__name__} {len(inputs)}", file=sys.stderr)
    return run_tasks(fn, shared, inputs, **options)

ray_folds.run_tasks = counted
sys.exit(main(sys.argv[1:]))
"""


def test_evaluate_on_ray_writes_the_report_and_curves_of_one_local_worker(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "index.duckdb"
    synthetic_index(db, "vfh", n_steps=24, seed=3, noise=3.0)  # errors between 0 and 1
    local = knotlog(capsys, "evaluate", "--db", str(db), "--out", str(tmp_path / "local"), *OPTIONS)
    assert local.code == 0, local.err
    with LoopbackNamespace() as namespace:
        done = namespace.run(
            sys.executable, "-c", COUNTING_TASKS, "evaluate", "--db", str(db),
            "--out", str(tmp_path / "ray"), *OPTIONS, "--ray",
        )  # fmt: skip
    assert done.returncode == 0, done.stderr
    tasks = [line.split()[1:] for line in done.stderr.splitlines() if line.startswith("tasks ")]
    # Every curve's points ran as tasks: 6 splits of 6 shares, 5 of 7 labelled shares.
    assert ["_learning_point", "36"] in tasks and ["_semi_point", "35"] in tasks
    assert ["nested_fold", "5"] in tasks  # the nested folds of the one outer repeat
    report = json.loads((tmp_path / "local" / "report.json").read_text())
    errors = [e for c in report["learning_curve"] + report["semi_supervised"]["curves"]
              for e in c["error"]]  # fmt: skip
    assert len(errors) == 6 + 3 * 7 and len(set(errors)) > 5  # curves that could differ
    names = sorted(path.name for path in (tmp_path / "local").iterdir())
    assert {"learning-curve.png", "semi-supervised.png", "confusion-vfh.png"} <= set(names)
    assert sorted(path.name for path in (tmp_path / "ray").iterdir()) == names
    for name in names:
        if name != "report.json":
            assert (tmp_path / "ray" / name).read_bytes() == (
                tmp_path / "local" / name
            ).read_bytes()
    # report.json holds the command as given: only its --out folder and --ray differ.
    reports = [json.loads((tmp_path / run / "report.json").read_text()) for run in ("local", "ray")]
    commands = [r["provenance"].pop("command") for r in reports]
    assert reports[0] == reports[1]
    assert [w for w in commands[1] if w not in commands[0]] == [str(tmp_path / "ray"), "--ray"]


def test_evaluate_without_ray_does_not_import_it(tmp_path: Path) -> None:
    db = tmp_path / "index.duckdb"
    synthetic_index(db, "traj", n_steps=24, seed=3)
    script = (
        "import sys; from knotlog.cli import main; "
        f"code = main(['evaluate', '--db', {str(db)!r}, '--out', {str(tmp_path / 'out')!r}, "
        "'--protocol', 'paper', '--features', 'traj', '--progress', 'never']); "
        "assert 'ray' not in sys.modules, 'ray imported'; sys.exit(code)"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr
