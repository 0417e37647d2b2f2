"""The `--ray` plumbing every command shares (knotlog.core.cluster), without a cluster:
what a user sees when Ray is missing or the address leads nowhere."""

from __future__ import annotations

import argparse
import sys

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
