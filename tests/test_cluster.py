"""The `--ray` plumbing every command shares (knotlog.core.cluster), without a cluster:
what a user sees when Ray is missing or the address leads nowhere, and `--workers` beside
`--ray`, one rule in `record`, `features` and `evaluate`."""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path

import pytest
from knotlog_runner import knotlog

from knotlog.cli import build_parser
from knotlog.core import cluster
from knotlog.core.errors import KnotlogError


def test_ray_option_takes_an_address_or_none_for_a_local_instance() -> None:
    parser = argparse.ArgumentParser()
    cluster.add_ray_argument(parser, work="the episodes")
    assert parser.parse_args([]).ray is None
    assert parser.parse_args(["--ray"]).ray == cluster.LOCAL
    assert parser.parse_args(["--ray", "ray://head:10001"]).ray == "ray://head:10001"


def test_a_missing_ray_is_one_line_naming_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # what an environment without Ray sees
    with pytest.raises(KnotlogError, match=r"pip install 'knotlog\[ray\]'"):
        cluster.import_ray()


def test_a_failed_task_keeps_a_knotlog_message_and_names_other_errors() -> None:
    class TaskError(Exception):
        def __init__(self, cause: BaseException) -> None:
            super().__init__("traceback\nof the task")
            self.cause = cause

    assert str(cluster.task_error(TaskError(KnotlogError("bad file x")))) == "bad file x"
    other = str(cluster.task_error(TaskError(ValueError("bad\nvalue"))))
    assert other == "a Ray task failed: ValueError: bad value"


def test_an_address_nothing_answers_at_is_one_line_at_once() -> None:
    with socket.socket() as closed:  # a port of this machine that nothing listens on
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        start = time.monotonic()
        with (
            pytest.raises(
                KnotlogError, match=rf"^--ray: cannot connect to the Ray cluster at {address}: "
            ),
            cluster.ray_session(address),
        ):
            pass
        assert time.monotonic() - start < cluster.CONNECT_TIMEOUT_S


def test_workers_size_a_local_instance_and_nothing_for_a_cluster() -> None:
    assert cluster.instance_cpus(cluster.LOCAL, workers=3) == 3
    assert cluster.instance_cpus(cluster.LOCAL, workers=None) is None  # the machine's CPUs
    assert cluster.instance_cpus("auto", workers=None) is None
    with pytest.raises(KnotlogError, match=r"^--workers with --ray ray://head:10001: "):
        cluster.instance_cpus("ray://head:10001", workers=1)


RAY_COMMANDS = {
    "record": ("record", "--out", "{tmp}/logs", "--episodes", "1"),
    "features": ("features", "--db", "{tmp}/index.duckdb"),
    "evaluate": ("evaluate", "--db", "{tmp}/index.duckdb", "--out", "{tmp}/report"),
}


@pytest.mark.parametrize("command", list(RAY_COMMANDS))
def test_workers_beside_a_cluster_address_is_one_line_before_ray_is_imported(
    command: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Without Ray importable, a command that went as far as connecting would say so.
    monkeypatch.setitem(sys.modules, "ray", None)
    args = [a.format(tmp=tmp_path) for a in RAY_COMMANDS[command]]
    done = knotlog(capsys, *args, "--ray", "10.0.0.1:6379", "--workers", "2")
    assert (done.code, done.out) == (1, "")
    assert done.err == (
        "knotlog: --workers with --ray 10.0.0.1:6379: the cluster's CPUs decide how many "
        "tasks run; --workers sizes only a Ray instance started for the run (--ray without "
        "ADDRESS)\n"
    )
    assert list(tmp_path.iterdir()) == []  # nothing written, no index opened


def test_workers_and_ray_say_the_same_rule_in_every_command() -> None:
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command in RAY_COMMANDS:
        options = {o: a for a in subparsers.choices[command]._actions for o in a.option_strings}
        assert options["--workers"].default is None, command  # 1 without --ray
        for option in ("--workers", "--ray"):
            assert str(options[option].help).endswith(cluster.RULE), (command, option)
