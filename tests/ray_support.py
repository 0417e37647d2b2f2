"""Real Ray clusters for the tests, each in a network namespace of its own whose only
interface is loopback (outside one, Ray listens on every interface and probes 8.8.8.8).

`LoopbackNamespace` holds the namespace open with a sleeping process and runs commands in
it (`nsenter`); `RayCluster` starts a head and worker nodes there with `ray start`, and
tears everything down by killing every process in the namespace (never `ray stop`, which
would stop every Ray of the machine). A machine where neither root nor an unprivileged
user namespace can make one skips these tests with the reason.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import pytest

from tests.knotlog_runner import KNOTLOG, REPO

RAY = Path(sys.executable).with_name("ray")
# For the driver and every node: no token (a test cluster on loopback), no usage stats,
# and a dead node noticed in seconds rather than Ray's default half a minute.
RAY_ENV = {
    "RAY_AUTH_MODE": "disabled",
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_health_check_period_ms": "1000",
    "RAY_health_check_failure_threshold": "3",
}
HEAD_PORT = 6390


def _unshare_command() -> list[str] | None:
    """How to make the namespace here: as root, or in a user namespace of one's own."""
    if shutil.which("unshare") is None or shutil.which("nsenter") is None:
        return None
    for command in (["unshare", "-n"], ["unshare", "-r", "-n"]):
        probe = subprocess.run([*command, "true"], capture_output=True, check=False)
        if probe.returncode == 0:
            return command
    return None


class LoopbackNamespace:
    """A network namespace whose only interface, loopback, is up; a context manager."""

    def __init__(self) -> None:
        command = _unshare_command()
        if command is None:
            pytest.skip("cannot make a network namespace here (needs root or user namespaces)")
        self._user = "-r" in command
        script = "ip link set lo up && echo ready && exec sleep infinity"
        self._holder = subprocess.Popen(
            [*command, "bash", "-c", script], stdout=subprocess.PIPE, text=True
        )
        assert self._holder.stdout is not None
        if self._holder.stdout.readline().strip() != "ready":
            self._holder.kill()
            pytest.skip("cannot bring up loopback in a new network namespace")

    def __enter__(self) -> LoopbackNamespace:
        return self

    def __exit__(self, *exc: object) -> None:
        self.kill_all()

    def prefix(self) -> list[str]:
        """The command prefix that runs a program inside the namespace."""
        user = ["-U", "--preserve-credentials"] if self._user else []
        return ["nsenter", "-t", str(self._holder.pid), *user, "-n", "--"]

    def env(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        return {**os.environ, **RAY_ENV, **(extra or {})}

    def run(
        self, *args: str | Path, timeout: float = 300, env: dict[str, str] | None = None
    ) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*self.prefix(), *map(str, args)],
            capture_output=True,
            text=True,
            cwd=REPO,
            env=self.env(env),
            timeout=timeout,
            check=False,
        )

    def popen(self, *args: str | Path, **options: Any) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [*self.prefix(), *map(str, args)], cwd=REPO, env=self.env(), text=True, **options
        )

    def knotlog(self, *args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
        """`knotlog ARGS` run inside the namespace, to its end."""
        return self.run(*KNOTLOG, *args, timeout=timeout)

    def pids(self) -> list[int]:
        """Every process in the namespace but the one holding it."""
        mine = os.readlink(f"/proc/{self._holder.pid}/ns/net")
        found = []
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == self._holder.pid:
                continue
            try:
                if os.readlink(entry / "ns" / "net") == mine:
                    found.append(int(entry.name))
            except OSError:  # gone meanwhile, or not ours to read
                continue
        return found

    def kill_all(self) -> None:
        """SIGKILL every process in the namespace, then the holder (ending the namespace)."""
        for _ in range(3):  # a dying raylet may still start a worker: sweep again
            pids = self.pids()
            if not pids:
                break
            for pid in pids:
                with suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.2)
        self._holder.kill()
        self._holder.wait()


class RayCluster:
    """Ray nodes of `cpus_per_node` CPUs each, started with `ray start` in `namespace`.

    `hidden` folders look empty to every node (a tmpfs over each, in a mount namespace of
    the nodes' own): the cluster of machines that do not share the driver's filesystem.
    """

    def __init__(
        self, namespace: LoopbackNamespace, *, temp_dir: Path, hidden: Sequence[Path] = ()
    ) -> None:
        self.namespace, self.temp_dir, self.hidden = namespace, temp_dir, list(hidden)
        self.address = f"127.0.0.1:{HEAD_PORT}"
        self.raylets: list[int] = []  # per node, in start order

    def _raylets(self) -> set[int]:
        return {
            pid
            for pid in self.namespace.pids()
            if "raylet" in Path(f"/proc/{pid}/comm").read_text(errors="replace")
        }

    def _start(self, *args: str) -> None:
        before = self._raylets()
        command: list[str | Path] = [RAY, "start", *args, "--disable-usage-stats"]
        if self.hidden:  # the nodes' processes inherit the mount namespace `ray start` has
            mounts = " && ".join(
                f'mount -t tmpfs tmpfs "${i + 1}"' for i in range(len(self.hidden))
            )
            script = f'{mounts} && shift {len(self.hidden)} && exec "$@"'
            command = ["unshare", "-m", "--propagation", "private", "sh", "-c", script, "sh",
                       *self.hidden, *command]  # fmt: skip
        done = self.namespace.run(*command, timeout=120)
        if done.returncode != 0:
            raise AssertionError(f"ray start {' '.join(args)} failed:\n{done.stderr}")
        (raylet,) = self._raylets() - before
        self.raylets.append(raylet)

    def start_head(self, *, cpus: int = 1) -> None:
        self._start(
            "--head",
            f"--num-cpus={cpus}",
            f"--port={HEAD_PORT}",
            f"--temp-dir={self.temp_dir}",
            "--include-dashboard=false",
        )

    def add_node(self, *, cpus: int = 1) -> None:
        self._start(f"--address={self.address}", f"--num-cpus={cpus}")

    def kill_node(self, node: int) -> None:
        """SIGKILL node `node`'s raylet: to the cluster, the node is lost."""
        os.kill(self.raylets[node], signal.SIGKILL)


@contextmanager
def ray_cluster(
    *, nodes: int = 2, cpus_per_node: int = 1, hidden: Sequence[Path] = ()
) -> Iterator[RayCluster]:
    """A cluster of `nodes` nodes on loopback, torn down at the end whatever happens; the
    `hidden` folders look empty to its nodes."""
    # Ray's socket paths live under the temp dir and must stay short (108 bytes).
    temp_dir = Path(tempfile.mkdtemp(prefix="kr-", dir="/tmp"))
    try:
        with LoopbackNamespace() as namespace:
            cluster = RayCluster(namespace, temp_dir=temp_dir, hidden=hidden)
            cluster.start_head(cpus=cpus_per_node)
            for _ in range(nodes - 1):
                cluster.add_node(cpus=cpus_per_node)
            yield cluster
    finally:
        shutil.rmtree(temp_dir, ignore_errors=True)
