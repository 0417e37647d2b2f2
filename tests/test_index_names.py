"""Odd names under a log folder never stop `knotlog index`: a file name that is not UTF-8
is indexed under an escaped key (and found again by `features`, `review` and `predict`),
a `--db` DuckDB cannot open is one line, and symbolic links that are not followed
(dangling, loops, links to folders) are counted and listed in `index_errors`."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from index_support import copy_episodes, rows, snapshot
from knotlog_runner import knotlog

from knotlog.analysis.index import keys
from knotlog.analysis.review import selection

ODD = os.fsdecode(b"episode-\xff.mcap")  # the byte 0xff is not UTF-8
LITERAL = "episode-\\xff.mcap"  # a name that is really backslash, x, f, f


@pytest.fixture
def odd_logs(recorded_one_worker: Path, tmp_path: Path) -> Path:
    logs = tmp_path / "logs"
    copy_episodes(recorded_one_worker, logs)
    shutil.copyfile(recorded_one_worker / "episode-1.mcap", logs / ODD)
    shutil.copyfile(recorded_one_worker / "episode-2.mcap", logs / LITERAL)
    return logs


def test_a_name_that_is_not_utf8_is_indexed_under_an_escaped_key_and_found_again(
    odd_logs: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = knotlog(capsys, "index", str(odd_logs))
    assert run.code == 0 and run.err == "", run.err
    assert "indexed    5" in run.out
    db = odd_logs / "index.duckdb"
    paths = dict(rows(db, "SELECT path, content_hash FROM episodes"))
    assert set(paths) == {
        "episode-0.mcap",
        "episode-1.mcap",
        "episode-2.mcap",
        "episode-\\xff.mcap",  # the byte, escaped
        "episode-\\\\xff.mcap",  # the backslash, escaped: the two names stay apart
    }
    assert paths["episode-\\xff.mcap"] == paths["episode-1.mcap"]
    assert paths["episode-\\\\xff.mcap"] == paths["episode-2.mcap"]
    assert rows(db, "SELECT count(*) FROM index_errors") == [(0,)]
    for key in paths:  # each key names its own file, both ways
        assert keys.file_key(keys.file_path(key, odd_logs), odd_logs) == key
    before = snapshot(db)
    again = knotlog(capsys, "index", str(odd_logs))
    assert again.code == 0 and "skipped    5 unchanged" in again.out and "removed    0" in again.out
    assert snapshot(db) == before

    con = selection.connect(db)
    try:
        chosen = selection.select(con, db, "step = 0")
        assert odd_logs.resolve() / ODD in {c.path for c in chosen}
        assert selection.episode_id_of(con, db, odd_logs / ODD) is not None
    finally:
        con.close()
    features = knotlog(capsys, "features", "--db", str(db), "--kind", "traj")
    assert features.code == 0, features.err
    ((odd_id,),) = rows(db, "SELECT episode_id FROM episodes WHERE path = 'episode-\\xff.mcap'")
    assert rows(db, f"SELECT count(*) > 0 FROM features WHERE episode_id = {odd_id}") == [(True,)]


def test_a_db_path_duckdb_cannot_take_is_one_line_naming_it(
    odd_logs: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    db = tmp_path / os.fsdecode(b"index-\xfe.duckdb")
    run = knotlog(capsys, "index", str(odd_logs), "--db", str(db))
    assert run.code == 1 and run.out == ""
    assert run.err == (
        f"knotlog: cannot open the index {tmp_path}/index-\\xfe.duckdb: DuckDB takes only "
        "UTF-8 file names; rename it or give another --db\n"
    )
    assert not db.exists()
    assert knotlog(capsys, "index", str(odd_logs)).code == 0
    shutil.copyfile(odd_logs / "index.duckdb", db)
    for command in (["query", "FROM steps"], ["features", "--kind", "traj"]):
        failed = knotlog(capsys, *command, "--db", str(db))
        assert failed.code == 1 and failed.err.count("\n") == 1, failed.err
        assert "index-\\xfe.duckdb: DuckDB takes only UTF-8 file names" in failed.err


def test_links_not_followed_are_counted_and_listed_and_go_when_fixed(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    copy_episodes(recorded_one_worker, logs)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (logs / "dangling.mcap").symlink_to("episode-9.mcap")
    (logs / "self.mcap").symlink_to("self.mcap")
    (logs / "up").symlink_to(".")
    (logs / "run-7").symlink_to(elsewhere)
    (logs / "good.mcap").symlink_to("episode-0.mcap")  # a link to an episode: followed
    run = knotlog(capsys, "index", str(logs), "--strict")
    assert run.code == 1  # --strict: something under the folder was not indexed
    assert "indexed    3" in run.out
    assert (
        "links      4 not followed (dangling, loops or to folders; see the index_errors table)"
        in run.out
    )
    db = logs / "index.duckdb"
    listed = dict(rows(db, "SELECT path, message FROM index_errors WHERE kind = 'link'"))
    assert listed == {
        "dangling.mcap": "dangling symbolic link (-> episode-9.mcap)",
        "self.mcap": "symbolic link loop (-> self.mcap)",
        "up": "symbolic link to a folder it is in (a loop; -> .), not followed",
        "run-7": f"symbolic link to a folder (-> {elsewhere}), not followed; "
        "index that folder itself",
    }
    assert sorted(run.err.splitlines()) == sorted(
        f"knotlog: warning: {logs / name}: {why}" for name, why in listed.items()
    )
    again = knotlog(capsys, "index", str(logs))
    assert again.code == 0 and again.err == "" and "links      4 not followed" in again.out
    assert dict(rows(db, "SELECT path, message FROM index_errors")) == listed

    (logs / "dangling.mcap").unlink()
    (logs / "dangling.mcap").symlink_to("episode-1.mcap")  # fixed
    (logs / "self.mcap").unlink()  # gone
    fixed = knotlog(capsys, "index", str(logs))
    assert fixed.code == 0 and "links      2 not followed" in fixed.out
    assert {p for (p,) in rows(db, "SELECT path FROM index_errors")} == {"up", "run-7"}
    assert rows(db, "SELECT count(*) FROM episodes") == [(3,)]
