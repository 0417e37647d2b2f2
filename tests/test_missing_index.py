"""Run outside the project's folder, where the default `logs/default` is not: every
command that reads the index says the one path it looked at is relative to the current
folder and names --db; `knotlog index` says the same of its default LOGDIR."""

from __future__ import annotations

from pathlib import Path

import pytest
from knotlog_runner import knotlog

READERS = [
    ("query", "SELECT 1"),
    ("features",),
    ("evaluate",),
    ("train",),
    ("review", "--where", "label = 'failure'"),
]


@pytest.mark.parametrize("args", READERS, ids=[args[0] for args in READERS])
def test_a_missing_default_index_is_one_line_naming_the_current_folder_and_db(
    args: tuple[str, ...],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    done = knotlog(capsys, *args)
    assert done.code == 1 and done.out == ""
    assert done.err == (
        f"knotlog: no index at logs/default/index.duckdb (relative to the current folder, "
        f"{tmp_path}); make one with `knotlog index`, or name another with --db FILE\n"
    )


def test_a_missing_index_given_by_its_absolute_path_is_named_as_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / "none.duckdb"
    done = knotlog(capsys, "query", "--db", str(db), "SELECT 1")
    assert done.code == 1
    assert done.err.startswith(f"knotlog: no index at {db}; make one with `knotlog index`")


def test_index_outside_the_project_says_where_it_looked_and_how_to_name_the_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    done = knotlog(capsys, "index")
    assert done.code == 1 and done.out == ""
    assert done.err == (
        f"knotlog: no folder logs/default (relative to the current folder, {tmp_path}), the "
        "default LOGDIR; name the folders of the episode files: knotlog index LOGDIR ... "
        "[--db FILE]\n"
    )
    assert not (tmp_path / "logs").exists()
