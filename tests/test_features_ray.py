"""`knotlog features --ray`: the same `features` table as `--workers 1`, row for row in
the order stored and vectors bit for bit, whether the workers read the episode files at
the driver's paths (a local Ray instance), cannot see them and get their bytes from the
driver (a two-node cluster whose nodes see the logs folder empty), or need none (clouds
from the index); a failed task and a cluster out of reach are one line."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from index_support import arrow_rows, copy_episodes, rows
from knotlog_runner import run_knotlog
from ray_support import LoopbackNamespace, RayCluster, ray_cluster


def assert_same_rows(db: Path, reference: Path) -> None:
    got, want = (arrow_rows(path, "SELECT * FROM features") for path in (db, reference))
    assert got.num_rows == want.num_rows > 0
    for name in want.column_names:
        if name == "vector":  # the values' bytes, not their float equality
            a, b = (t.column(name).combine_chunks() for t in (got, want))
            assert a.offsets.to_pylist() == b.offsets.to_pylist()
            assert np.asarray(a.values).tobytes() == np.asarray(b.values).tobytes()
        else:
            assert got.column(name).to_pylist() == want.column(name).to_pylist(), name


def summary(done: subprocess.CompletedProcess[str], name: str) -> str:
    (line,) = [line for line in done.stdout.splitlines() if line.startswith(name)]
    return " ".join(line.split()[1:])


def indexed(recording: Path, folder: Path, *options: str) -> Path:
    """The recording copied into `folder` and indexed there; the index."""
    copy_episodes(recording, folder)
    done = run_knotlog("index", str(folder), *options)
    assert done.returncode == 0, done.stderr
    return folder / "index.duckdb"


@pytest.fixture(scope="module")
def reference(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Every kind's features of the small recording by one local worker."""
    db = indexed(recorded_one_worker, tmp_path_factory.mktemp("reference") / "logs")
    done = run_knotlog("features", "--db", str(db), "--workers", "1")
    assert done.returncode == 0, done.stderr
    return db


@pytest.fixture(scope="module")
def far_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[RayCluster, Path]]:
    """A two-node cluster, and a folder that looks empty to its nodes: the machines of a
    cluster that does not share the driver's filesystem."""
    folder = tmp_path_factory.mktemp("far")
    with ray_cluster(nodes=2, hidden=[folder]) as cluster:
        yield cluster, folder


def test_features_on_a_local_ray_instance_equal_those_of_one_local_worker(
    recorded_one_worker: Path, reference: Path, tmp_path: Path
) -> None:
    db = indexed(recorded_one_worker, tmp_path / "logs")
    with LoopbackNamespace() as namespace:
        done = namespace.knotlog("features", "--db", str(db), "--ray", "--workers", "2")
    assert done.returncode == 0, done.stderr
    assert summary(done, "ray").startswith("a local Ray instance, 2 CPUs")
    assert summary(done, "files") == "3 read by the workers at the driver's paths"
    assert_same_rows(db, reference)


@pytest.mark.parametrize(
    ("index_options", "files"),
    [
        ((), "3 of 3 shipped by the driver (a worker could not read"),
        (("--clouds",), "none read (clouds from the index)"),
    ],
    ids=["files-shipped", "clouds-from-the-index"],
)
def test_workers_that_cannot_see_the_files_get_their_bytes_or_need_none(
    recorded_one_worker: Path,
    reference: Path,
    far_cluster: tuple[RayCluster, Path],
    index_options: tuple[str, ...],
    files: str,
) -> None:
    cluster, far = far_cluster
    db = indexed(recorded_one_worker, far / "-".join(["index", *index_options]), *index_options)
    done = cluster.namespace.knotlog("features", "--db", str(db), "--ray", cluster.address)
    assert done.returncode == 0, done.stderr
    assert summary(done, "ray").startswith(f"the Ray cluster at {cluster.address}, 2 CPUs")
    assert summary(done, "files").startswith(files)
    assert_same_rows(db, reference)


def test_a_failed_task_is_one_line_and_the_episodes_written_stay(
    recorded_one_worker: Path, reference: Path, far_cluster: tuple[RayCluster, Path]
) -> None:
    cluster, far = far_cluster
    db = indexed(recorded_one_worker, far / "damaged")
    damaged = sorted(db.parent.glob("*.mcap"))[-1]
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    done = cluster.namespace.knotlog(
        "features", "--db", str(db), "--ray", cluster.address, "--kind", "traj"
    )
    assert done.returncode == 1 and done.stdout == ""
    (line,) = [line for line in done.stderr.splitlines() if line.startswith("knotlog: ")]
    assert line.startswith(f"knotlog: {damaged}: truncated or unfinished MCAP file")
    assert "Traceback" not in done.stderr
    want = (
        "SELECT episode_id, step, vector_indices, vector_values FROM features "
        "WHERE kind = 'traj' ORDER BY 1, 2"
    )
    written, whole = rows(db, want), rows(reference, want)
    episodes = {episode for episode, *_ in written}
    assert written == [row for row in whole if row[0] in episodes]  # whole episodes only
    (damaged_id,) = rows(db, f"SELECT episode_id FROM episodes WHERE path = '{damaged.name}'")[0]
    assert damaged_id not in episodes


def test_a_cluster_out_of_reach_is_one_line_and_leaves_the_index_as_it_was(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    db = indexed(recorded_one_worker, tmp_path / "logs")
    before = db.read_bytes()
    with LoopbackNamespace() as namespace:  # nothing listens on this port in there
        done = namespace.knotlog("features", "--db", str(db), "--ray", "127.0.0.1:6390")
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr == (
        "knotlog: --ray: cannot connect to the Ray cluster at 127.0.0.1:6390: Connection refused\n"
    )
    assert db.read_bytes() == before
