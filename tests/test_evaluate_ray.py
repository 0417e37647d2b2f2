"""`knotlog evaluate --ray`: the folds fitted as tasks of a local Ray instance (in a
loopback-only network namespace) give the report that `--workers 1` gives, byte for
byte; without `--ray`, nothing imports Ray."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from knotlog_runner import REPO, knotlog
from learn_support import synthetic_index

from tests.ray_support import LoopbackNamespace

OPTIONS = ("--features", "traj", "--repeats", "1", "--permutations", "1", "--progress", "never")


def test_evaluate_on_ray_writes_the_report_of_one_local_worker(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "index.duckdb"
    synthetic_index(db, "traj", n_steps=24, seed=3)
    shutil.copy(db, tmp_path / "ray.duckdb")
    local = knotlog(capsys, "evaluate", "--db", str(db), "--out", str(tmp_path / "local"), *OPTIONS)
    assert local.code == 0, local.err
    with LoopbackNamespace() as namespace:
        done = namespace.knotlog(
            "evaluate", "--db", str(tmp_path / "ray.duckdb"), "--out", str(tmp_path / "ray"),
            *OPTIONS, "--ray",
        )  # fmt: skip
    assert done.returncode == 0, done.stderr
    for name in ("report.json", "report.md", "confusion-traj.png"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()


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
