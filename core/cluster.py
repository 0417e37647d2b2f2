"""Running a command's work on Ray: the `--ray [ADDRESS]` option and the one rule for
`--workers K` beside it, the session that connects to a cluster (or starts a local
instance) and checks that its workers run this knotlog, and the watch that names a lost
node in one warning line.

Ray is an optional extra (`pip install 'knotlog[ray]'`): nothing imports it unless a
command is given `--ray`. The work itself (which tasks, what they return) belongs to the
command; results never depend on where a task ran.
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from knotlog.core.cli import positive_int, warn
from knotlog.core.errors import KnotlogError
from knotlog.core.progress import ProgressMode, Status
from knotlog.core.terminal import one_line

LOCAL = "local"  # `--ray` with no address (or this one): a Ray instance started for the run
INSTALL_HINT = "pip install 'knotlog[ray]'"
TASK_RETRIES = 3  # a task whose worker or node dies runs again, up to this many times
WATCH_PERIOD_S = 1.0
CONNECT_TIMEOUT_S = 5.0  # for the TCP connection tried before ray.init


# `--workers K` always counts this machine's processes; beside `--ray`, so:
RULE = (
    f"--workers K beside --ray: with no ADDRESS (or '{LOCAL}'), K CPUs for the Ray instance "
    "started for the run (default: this machine's); with an ADDRESS, refused (the "
    "cluster's CPUs decide)"
)


def add_workers_argument(
    parser: argparse._ActionsContainer,
    *,
    what: str,
    kind: Callable[[str], int] = positive_int,
) -> None:
    """`--workers K` of a command that also takes `--ray`: `what` K local processes do
    (`kind` parses K); None when absent, so that the command can tell 1 from nothing
    beside `--ray` (`instance_cpus`). The help ends with the rule, the same in every command."""
    parser.add_argument(
        "--workers", type=kind, default=None, metavar="K", help=f"{what} (default: 1); {RULE}"
    )


def add_ray_argument(parser: argparse._ActionsContainer, *, work: str) -> None:
    """`--ray [ADDRESS]`: run `work` as Ray tasks (None when absent, LOCAL with no address)."""
    parser.add_argument(
        "--ray",
        nargs="?",
        const=LOCAL,
        default=None,
        metavar="ADDRESS",
        help=f"run {work} as Ray tasks on the cluster at ADDRESS, as ray.init takes it "
        f"(auto, HOST:PORT, ray://HOST:10001); with no ADDRESS or '{LOCAL}', on a Ray "
        f"instance started on this machine for the run (Ray is the extra {INSTALL_HINT}); "
        f"results are the same as with local workers; {RULE}",
    )


def instance_cpus(address: str, *, workers: int | None) -> int | None:
    """The CPUs of the Ray instance `--ray ADDRESS` starts beside `--workers K` (`workers`,
    None when not given: this machine's); None for a cluster, whose CPUs decide.

    Raises
    ------
    KnotlogError
        `--workers` was given with a cluster's address: it would size nothing.
    """
    if address == LOCAL:
        return workers
    if workers is not None:
        raise KnotlogError(
            f"--workers with --ray {address}: the cluster's CPUs decide how many tasks run; "
            "--workers sizes only a Ray instance started for the run (--ray without ADDRESS)"
        )
    return None


def import_ray() -> ModuleType:
    try:
        import ray
    except ImportError:
        raise KnotlogError(f"--ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


@dataclass
class RaySession:
    """A connected Ray driver: `ray` (the module) and the cluster's CPU count."""

    ray: ModuleType
    address: str
    cpus: int
    watch: NodeWatch = field(init=False)

    def __post_init__(self) -> None:
        self.watch = NodeWatch(self.ray)


@contextmanager
def ray_session(
    address: str, *, local_cpus: int | None = None, progress: ProgressMode | None = None
) -> Iterator[RaySession]:
    """Connect to the cluster at `address` (or start a local instance of `local_cpus`
    CPUs, `--workers`' K: `instance_cpus`), check that its workers import the same knotlog,
    and disconnect at the end. With `progress`, a spinner shows while that takes (a few
    seconds; none when the caller shows its own).

    Raises
    ------
    KnotlogError
        `local_cpus` with a cluster's address (before anything else), Ray is not installed,
        the cluster cannot be reached, or its workers run another knotlog (or none).
    """
    cpus = instance_cpus(address, workers=local_cpus)
    ray = import_ray()
    options: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address == LOCAL:
        # "local": a new instance even where `ray start` ran or RAY_ADDRESS is set (with
        # no address, ray.init would join that cluster instead).
        options |= {"address": "local", "num_cpus": cpus, "include_dashboard": False}
    else:
        options["address"] = address
    where = "a local Ray instance" if address == LOCAL else f"the Ray cluster at {address}"
    waiting = Status(progress or "never", f"ray: connecting to {where}")
    with waiting:
        _check_answers(address, where)
        try:
            ray.init(**options)
        except Exception as e:  # Ray raises ConnectionError, RuntimeError, ValueError, ...
            raise KnotlogError(f"--ray: cannot connect to {where}: {one_line(e)}") from None
    with _quiet_error_channel():
        try:
            with waiting:
                _check_workers(ray, where)
            total = int(ray.cluster_resources().get("CPU", 0))
            if total < 1:
                raise KnotlogError(f"--ray: {where} has no CPUs to run tasks on")
            yield RaySession(ray, address, total)
        finally:
            ray.shutdown()


def _check_answers(address: str, where: str) -> None:
    """`ray.init` retries an address nothing answers at for minutes (about 12 for
    HOST:PORT, 30 s for ray://HOST:PORT): try a TCP connection there first. (`auto` and
    LOCAL are for Ray to resolve; it says at once when there is nothing.)"""
    host, sep, port = address.split("://", 1)[-1].rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except (OSError, OverflowError) as e:  # OverflowError: a port past 65535
        why = "timed out" if isinstance(e, TimeoutError) else (getattr(e, "strerror", "") or e)
        raise KnotlogError(f"--ray: cannot connect to {where}: {one_line(why)}") from None


@contextmanager
def _quiet_error_channel() -> Iterator[None]:
    """Ray's driver prints every message of the cluster's error channel to *stdout* (a
    lost node is 30 lines of raylet log there), which would mix into a command's output:
    route them to stderr, and drop the raylet's, since `NodeWatch` says the same in one
    line. (Ray looks the printer up by name on each message, so replacing it is enough;
    restored at the end.)"""
    from ray._private import worker

    printer = getattr(worker, "print_to_stdstream", None)
    if printer is None:  # another Ray: leave it as it is
        yield
        return

    def to_stderr(data: dict[str, Any], ignore_prefix: bool) -> None:
        if data.get("pid") == "raylet":
            return
        printer({**data, "is_err": True}, ignore_prefix)

    worker.print_to_stdstream = to_stderr
    try:
        yield
    finally:
        worker.print_to_stdstream = printer


def _worker_versions() -> tuple[str, str]:
    import knotlog

    return knotlog.__version__, "{}.{}".format(*sys.version_info[:2])


def _check_workers(ray: ModuleType, where: str) -> None:
    """A worker that cannot import knotlog, or runs another version, would fail every task
    with a traceback, or worse, compute something else: refuse in one line instead."""
    mine = _worker_versions()
    try:
        theirs = ray.get(ray.remote(num_cpus=0)(_worker_versions).remote())
    except Exception as e:
        raise KnotlogError(
            f"--ray: the workers of {where} cannot run knotlog ({one_line(e)}); install the "
            "same knotlog on every node"
        ) from None
    if tuple(theirs) != mine:
        raise KnotlogError(
            f"--ray: the workers of {where} run knotlog {theirs[0]} on Python {theirs[1]}, "
            f"this driver knotlog {mine[0]} on Python {mine[1]}; install the same on every node"
        )


class NodeWatch:
    """Warns once, in one line, for each node of the cluster that dies while work runs
    (Ray runs that node's tasks again elsewhere: `TASK_RETRIES`)."""

    def __init__(self, ray: ModuleType) -> None:
        self._ray = ray
        self._checked = 0.0
        # Nodes dead before the work began were not lost by it.
        self._dead = {n["NodeID"] for n in self._nodes() if not n.get("Alive", True)}

    def _nodes(self) -> list[dict[str, Any]]:
        try:
            return list(self._ray.nodes())
        except Exception:  # the GCS busy or restarting: look again next time
            return []

    def poll(self) -> list[str]:
        """The lines warned (at most one check per `WATCH_PERIOD_S`)."""
        now = time.monotonic()
        if now - self._checked < WATCH_PERIOD_S:
            return []
        self._checked = now
        lines = []
        for node in self._nodes():
            node_id = node["NodeID"]
            if node.get("Alive", True) or node_id in self._dead:
                continue
            self._dead.add(node_id)
            address = node.get("NodeManagerAddress", "?")
            lines.append(
                f"ray: lost node {address} ({node_id[:12]}); its tasks run again elsewhere"
            )
        for line in lines:
            warn(line)
        return lines


def task_error(e: BaseException) -> KnotlogError:
    """A failed task as one line: a KnotlogError raised in the task keeps its message."""
    cause = getattr(e, "cause", None)
    if isinstance(cause, KnotlogError):
        return KnotlogError(str(cause))
    if isinstance(cause, BaseException):
        return KnotlogError(f"a Ray task failed: {type(cause).__name__}: {one_line(cause)}")
    return KnotlogError(f"a Ray task failed: {type(e).__name__}: {one_line(e)}")
