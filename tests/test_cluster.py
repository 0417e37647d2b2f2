"""The `--ray` plumbing every command shares (knotlog.core.cluster), without a cluster:
what a user sees when Ray is missing or the address leads nowhere."""

from __future__ import annotations

import argparse
import socket
import sys
import time

import pytest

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
