"""`knotlog features`: every indexed step's vectors in the `features` table, computed once
per parameter set, the same by any route (MCAP file or `clouds` table, any --workers), and
one-line errors for a missing or empty index or a missing episode file."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import duckdb
import pytest
from index_support import copy_episodes, rows
from knotlog_runner import run_knotlog

from knotlog.analysis import feature_kinds
from knotlog.analysis.features import TrajectoryOnly, TrajectoryShapeContext


def n_features(kind: str, **params: object) -> int:
    """The length of a `kind` vector with these parameters, as the transformer says."""
    return int(feature_kinds.make_estimators([kind], {kind: params})[kind].n_features_out_)


TSC_DEFAULT, TRAJ_DEFAULT = n_features("tsc"), n_features("traj")


def knotlog(*args: str) -> subprocess.CompletedProcess[str]:
    return run_knotlog(*args, timeout=600)


def indexed(recording: Path, target: Path, *options: str) -> Path:
    """A copy of the recording in `target`, indexed; the index's path."""
    copy_episodes(recording, target)
    done = knotlog("index", str(target), *options)
    assert done.returncode == 0, done.stderr
    return target / "index.duckdb"


def features(db: Path, *options: str) -> subprocess.CompletedProcess[str]:
    return knotlog("features", "--db", str(db), *options)


def computed(out: str) -> str:
    (line,) = [line for line in out.splitlines() if line.startswith("computed")]
    return " ".join(line.split()[1:])


def expected_hash(kind: str, params: dict[str, object]) -> str:
    text = json.dumps({"kind": kind, "params": params}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def vectors(db: Path) -> list[tuple[object, ...]]:
    return rows(
        db,
        "SELECT episode_id, step, kind, params_hash, vector_indices, vector_values "
        "FROM features ORDER BY 1, 2, 3",
    )


@pytest.fixture(scope="module")
def from_files(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An index without clouds, features computed once (reading the MCAP files)."""
    db = indexed(recorded_one_worker, tmp_path_factory.mktemp("features") / "logs")
    done = features(db, "--kind", "tsc,traj")
    assert done.returncode == 0, done.stderr
    ((n_steps,),) = rows(db, "SELECT count(*) FROM steps")
    assert computed(done.stdout) == f"{2 * n_steps} (tsc {n_steps}, traj {n_steps})"
    assert done.stderr == ""
    return db


def test_one_row_per_step_and_kind(from_files: Path) -> None:
    ((n_steps,),) = rows(from_files, "SELECT count(*) FROM steps")
    assert n_steps > 0
    got = rows(
        from_files,
        "SELECT kind, count(*), count(DISTINCT (episode_id, step)), min(n_values), "
        "max(n_values), min(len(v)), max(len(v)), count(DISTINCT params_hash) FROM "
        "(SELECT *, dense_vector(n_values, vector_indices, vector_values) AS v FROM features) "
        "GROUP BY kind ORDER BY kind",
    )
    assert got == [
        ("traj", n_steps, n_steps, TRAJ_DEFAULT, TRAJ_DEFAULT, TRAJ_DEFAULT, TRAJ_DEFAULT, 1),
        ("tsc", n_steps, n_steps, TSC_DEFAULT, TSC_DEFAULT, TSC_DEFAULT, TSC_DEFAULT, 1),
    ]
    missing = rows(
        from_files,
        "SELECT count(*) FROM steps s JOIN episodes e USING (episode_id) WHERE NOT EXISTS "
        "(SELECT 1 FROM features f WHERE f.episode_id = s.episode_id AND f.step = s.step "
        "AND f.content_hash = e.content_hash)",
    )
    assert missing == [(0,)]
    hashes = dict(rows(from_files, "SELECT DISTINCT kind, params_hash FROM features"))
    tsc_params = json.loads(json.dumps(TrajectoryShapeContext().get_params()))
    traj_params = json.loads(json.dumps(TrajectoryOnly().get_params()))
    assert hashes == {
        "tsc": expected_hash("tsc", tsc_params),
        "traj": expected_hash("traj", traj_params),
    }
    # Shape contexts are mostly zeros: every TSC row is stored as its non-zero values.
    ((all_sparse, longest),) = rows(
        from_files,
        "SELECT bool_and(vector_indices IS NOT NULL), max(len(vector_values)) "
        "FROM features WHERE kind = 'tsc'",
    )
    assert all_sparse and longest < TSC_DEFAULT // 10
    # The scene is in the vectors: every step's TSC has non-zero bins.
    assert rows(from_files, "SELECT min(len(list_filter(vector_values, lambda v: v != 0))) "
                "FROM features WHERE kind = 'tsc'")[0][0] > 0  # fmt: skip


def test_second_run_computes_nothing_and_new_parameters_recompute(
    from_files: Path, tmp_path: Path
) -> None:
    db = tmp_path / "index.duckdb"
    shutil.copytree(from_files.parent, tmp_path, dirs_exist_ok=True)
    before = vectors(db)
    again = features(db, "--kind", "tsc,traj")
    assert again.returncode == 0, again.stderr
    assert computed(again.stdout) == "0 (tsc 0, traj 0)"
    assert vectors(db) == before

    n_steps = len(before) // 2
    changed = features(db, "--kind", "tsc,traj", "--param", "tsc.T=3")
    assert changed.returncode == 0, changed.stderr
    assert computed(changed.stdout) == f"{n_steps} (tsc {n_steps}, traj 0)"
    lengths = rows(db, "SELECT kind, min(n_values), max(n_values), count(*) "
                   "FROM features GROUP BY kind ORDER BY kind")  # fmt: skip
    assert lengths == [
        ("traj", TRAJ_DEFAULT, TRAJ_DEFAULT, n_steps),
        ("tsc", n_features("tsc", T=3), n_features("tsc", T=3), n_steps),
    ]
    assert [r for r in vectors(db) if r[2] == "traj"] == [r for r in before if r[2] == "traj"]
    back = features(db, "--kind", "tsc")
    assert computed(back.stdout) == f"{n_steps} (tsc {n_steps})"
    assert vectors(db) == before


def test_same_vectors_from_the_clouds_table_and_any_workers(
    recorded_one_worker: Path, from_files: Path, tmp_path: Path
) -> None:
    db = indexed(recorded_one_worker, tmp_path / "logs", "--clouds")
    assert rows(db, "SELECT count(*) FROM clouds")[0][0] > 0
    for path in (tmp_path / "logs").glob("*.mcap"):
        path.unlink()  # clouds come from the index: the files are not needed
    done = features(db, "--kind", "tsc,traj", "--workers", "3")
    assert done.returncode == 0, done.stderr
    assert vectors(db) == vectors(from_files)


def test_removed_episode_rows_go(from_files: Path, tmp_path: Path) -> None:
    shutil.copytree(from_files.parent, tmp_path, dirs_exist_ok=True)
    db = tmp_path / "index.duckdb"
    first = sorted(tmp_path.glob("*.mcap"))[0]
    first.unlink()
    assert knotlog("index", str(tmp_path)).returncode == 0
    done = features(db, "--kind", "tsc,traj")
    assert done.returncode == 0, done.stderr
    assert computed(done.stdout).startswith("0 ")
    ((n_steps,),) = rows(db, "SELECT count(*) FROM steps")
    assert rows(db, "SELECT count(*) FROM features") == [(2 * n_steps,)]


def one_line_error(done: subprocess.CompletedProcess[str], *words: str) -> None:
    assert done.returncode == 1, done.stderr
    assert done.stdout == ""
    assert len(done.stderr.splitlines()) == 1, done.stderr
    assert done.stderr.startswith("knotlog: ")
    assert "Traceback" not in done.stderr
    for word in words:
        assert word in done.stderr


def test_missing_index(tmp_path: Path) -> None:
    db = tmp_path / "nowhere" / "index.duckdb"
    one_line_error(features(db), "no index at", str(db))
    assert not db.exists()


def test_empty_index(tmp_path: Path) -> None:
    (tmp_path / "logs").mkdir()
    assert knotlog("index", str(tmp_path / "logs")).returncode == 0
    one_line_error(features(tmp_path / "logs" / "index.duckdb"), "holds no steps")


def test_not_an_index(tmp_path: Path) -> None:
    db = tmp_path / "other.duckdb"
    duckdb.connect(str(db)).close()
    one_line_error(features(db), "not a knotlog index")


def test_missing_episode_file(from_files: Path, tmp_path: Path) -> None:
    shutil.copytree(from_files.parent, tmp_path, dirs_exist_ok=True)
    db = tmp_path / "index.duckdb"
    gone = sorted(tmp_path.glob("*.mcap"))[-1]
    gone.unlink()
    one_line_error(features(db, "--kind", "vfh"), gone.name, "episode file is gone")
    assert rows(db, "SELECT count(*) FROM features WHERE kind = 'vfh'") == [(0,)]


def test_a_damaged_episode_file_is_one_line_by_one_worker_or_several(
    from_files: Path, tmp_path: Path
) -> None:
    shutil.copytree(from_files.parent, tmp_path, dirs_exist_ok=True)
    db = tmp_path / "index.duckdb"
    damaged = sorted(tmp_path.glob("*.mcap"))[0]  # the first: no episode is written
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    for workers in ("2", "1"):  # from a worker process, the error is pickled back
        done = features(db, "--kind", "vfh", "--workers", workers)
        one_line_error(done, damaged.name, "truncated or unfinished MCAP file")


def test_bad_arguments(from_files: Path) -> None:
    for options in (("--kind", "tsc,sift"), ("--param", "T=3"), ("--workers", "0")):
        done = features(from_files, *options)
        assert done.returncode == 2 and len(done.stderr.splitlines()) == 1, done.stderr
    done = features(from_files, "--kind", "tsc", "--param", "tsc.T=0")
    assert done.returncode == 1 and "invalid tsc parameters" in done.stderr, done.stderr
