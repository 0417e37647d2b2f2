"""`knotlog record --ray` on real Ray clusters of this machine (each in a loopback-only
network namespace, tests/ray_support.py): the files are byte for byte those of
`--workers 1`, also when a node dies mid-recording; an address where no cluster listens
is one line; with no address, a local Ray instance (of `--workers` CPUs) resumes a
recording and records the same files."""

from __future__ import annotations

import filecmp
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from subprocess import PIPE, Popen
from typing import Any

import pytest
from knotlog_runner import KNOTLOG, run_knotlog
from ray_support import LoopbackNamespace, RayCluster, ray_cluster

# Six episodes of one step each: a few seconds per task, enough for two nodes to share.
SIX_EPISODES = ("--episodes", "6", "--max-steps", "1", "--seed", "0", "--progress", "never")
TASK_TITLE = "ray::record_on_worker"  # a Ray worker's process title while it runs the task


@pytest.fixture(scope="module")
def recorded_by_one_worker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The six episodes recorded locally by `--workers 1`: the files to match."""
    out = tmp_path_factory.mktemp("ray-reference") / "logs"
    done = run_knotlog("record", "--out", str(out), "--workers", "1", *SIX_EPISODES)
    assert done.returncode == 0, done.stderr
    return out


def names(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir())


def assert_same_files(out: Path, reference: Path, count: int) -> None:
    """`out` holds exactly the first `count` episodes of `reference`, byte for byte."""
    expected = [f"episode-{i}.mcap" for i in range(count)]
    assert names(out) == sorted(expected)
    for name in expected:
        assert filecmp.cmp(out / name, reference / name, shallow=False), name


def test_a_two_node_cluster_records_the_files_of_one_local_worker(
    recorded_by_one_worker: Path, tmp_path: Path
) -> None:
    out = tmp_path / "logs"
    with ray_cluster(nodes=2) as cluster:
        done = cluster.namespace.knotlog("record", "--ray", cluster.address, "--out", str(out),
                                         *SIX_EPISODES)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "episodes      6" in done.stdout
    assert_same_files(out, recorded_by_one_worker, 6)


@contextmanager
def recording(namespace: LoopbackNamespace, *args: str, **popen: Any) -> Iterator[Popen[str]]:
    """`knotlog record ARGS` of the six episodes running in `namespace`, its output piped;
    killed at the end if it still runs."""
    proc = namespace.popen(*KNOTLOG, "record", *args, *SIX_EPISODES, stdout=PIPE, stderr=PIPE,
                           **popen)  # fmt: skip
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def wait_until(proc: Popen[str], ready: Callable[[], bool]) -> None:
    deadline = time.monotonic() + 240
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the moment to act never came"
        time.sleep(0.1)


def a_file_is_finished(out: Path) -> bool:
    return bool(list(out.glob("*.mcap")))


def running_task_on(cluster: RayCluster, node: int) -> bool:
    """Whether a worker of node `node` (a child of its raylet) is running a task."""
    for pid in cluster.namespace.pids():
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            title = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        parent = int(stat.rsplit(")", 1)[1].split()[1])
        if parent == cluster.raylets[node] and title.startswith(TASK_TITLE.encode()):
            return True
    return False


@pytest.fixture
def node_tmpdir(monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """TMPDIR of the nodes about to start, removed at the end: the task a lost node was
    running leaves its temporary folder behind (short: Ray's sockets may live there)."""
    folder = Path(tempfile.mkdtemp(prefix="kt-", dir="/tmp"))
    monkeypatch.setenv("TMPDIR", str(folder))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def test_a_node_lost_mid_recording_is_one_warning_and_the_files_stay_the_same(
    recorded_by_one_worker: Path, tmp_path: Path, node_tmpdir: Path
) -> None:
    out = tmp_path / "logs"
    with ray_cluster(nodes=2) as cluster:
        address = cluster.address
        with recording(cluster.namespace, "--ray", address, "--out", str(out)) as proc:
            wait_until(proc, lambda: a_file_is_finished(out) and running_task_on(cluster, 1))
            cluster.kill_node(1)
            stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    lost = [line for line in stderr.splitlines() if "lost node" in line]
    assert len(lost) == 1, stderr
    assert lost[0].startswith("knotlog: warning: ray: lost node 127.0.0.1 ")
    assert "episodes      6" in stdout
    assert_same_files(out, recorded_by_one_worker, 6)


def test_an_address_where_no_cluster_listens_is_one_line_and_writes_nothing(
    tmp_path: Path,
) -> None:
    out = tmp_path / "logs"
    with LoopbackNamespace() as namespace:
        done = namespace.knotlog("record", "--ray", "127.0.0.1:1", "--out", str(out),
                                 *SIX_EPISODES, timeout=120)  # fmt: skip
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr == (
        "knotlog: --ray: cannot connect to the Ray cluster at 127.0.0.1:1: Connection refused\n"
    )
    assert not out.exists()


def test_a_local_ray_instance_resumes_a_steps_recording_to_its_prefix(
    recorded_by_one_worker: Path, tmp_path: Path
) -> None:
    """`--ray` with no address: two finished episodes and a `.partial` in `--out`; `--steps
    4` (one step per episode) records episodes 2 and 3 on the local instance, discards the
    `.partial`, and deletes any episode its second CPU ran past the prefix."""
    out = tmp_path / "logs"
    out.mkdir()
    for name in ("episode-0.mcap", "episode-1.mcap"):
        shutil.copyfile(recorded_by_one_worker / name, out / name)
    (out / "episode-2.mcap.partial").write_bytes(b"an interrupted episode")
    steps = ("--steps", "4", *SIX_EPISODES[2:])
    with LoopbackNamespace() as namespace:
        done = namespace.knotlog("record", "--ray", "--resume", "--out", str(out), *steps)
    assert done.returncode == 0, done.stderr
    assert "steps         4" in done.stdout and "episodes      4" in done.stdout
    assert_same_files(out, recorded_by_one_worker, 4)


def test_workers_size_the_local_ray_instance_that_records_the_same_files(
    recorded_by_one_worker: Path, tmp_path: Path
) -> None:
    """`--ray --workers 1`: a local instance of one CPU, one episode in flight at a time."""
    out = tmp_path / "logs"
    two = ("--episodes", "2", *SIX_EPISODES[2:])
    with LoopbackNamespace() as namespace:
        done = namespace.knotlog("record", "--ray", "--workers", "1", "--out", str(out), *two)
    assert done.returncode == 0, done.stderr
    assert "episodes      2" in done.stdout
    assert_same_files(out, recorded_by_one_worker, 2)


@pytest.mark.slow  # a minute idle; the other Ray tests hold the same path for every episode
def test_a_guarded_recording_on_ray_is_that_of_one_local_worker(tmp_path: Path) -> None:
    """`--guard` on a local Ray instance: the model's bytes travel with each task, and the
    files are those `--workers 1` records with the same model."""
    from guard_support import save_model, synthetic_model

    model = save_model(synthetic_model("traj"), tmp_path / "traj.knotlog-model")
    guard = ("--guard", str(model), "--candidates", "3", "--episodes", "2", *SIX_EPISODES[2:])
    local, on_ray = tmp_path / "local", tmp_path / "ray"
    done = run_knotlog("record", "--workers", "1", "--out", str(local), *guard)
    assert done.returncode == 0, done.stderr
    with LoopbackNamespace() as namespace:
        done = namespace.knotlog("record", "--ray", "--workers", "2", "--out", str(on_ray),
                                 *guard)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert_same_files(on_ray, local, 2)


def default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_cancels_the_tasks_of_a_local_instance_and_keeps_complete_files_only(
    recorded_by_one_worker: Path, tmp_path: Path
) -> None:
    out = tmp_path / "logs"
    # In its own process group, as a shell job, with Ctrl-C's default action (a test
    # runner started in the background, `pytest &`, would pass SIGINT on ignored).
    job = {"start_new_session": True, "preexec_fn": default_sigint}
    with (
        LoopbackNamespace() as namespace,
        recording(namespace, "--ray", "--out", str(out), **job) as proc,
    ):
        wait_until(proc, lambda: a_file_is_finished(out))
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (proc.returncode, stderr[-3000:])
    assert stderr.splitlines()[-1] == "knotlog: interrupted"
    finished = names(out)
    assert finished and len(finished) < 6 and not list(out.glob("*.partial"))
    for name in finished:
        assert filecmp.cmp(out / name, recorded_by_one_worker / name, shallow=False), name
