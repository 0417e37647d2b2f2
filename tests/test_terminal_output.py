"""What reaches the terminal: text from files (channel and schema names, query results,
`index_errors` messages, file names) is escaped, never raw; a failed write to standard
output is one line and exit status 1; `knotlog info` reports each bad file and goes on."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from index_support import copy_episodes
from knotlog_runner import knotlog, run_knotlog
from mcap.writer import Writer

from knotlog.core.terminal import one_line, printable

# An OSC title change, a colour, a carriage return and a right-to-left override: what a
# hostile name would send to a terminal.
HOSTILE = "evil\x1b]0;pwned\x07\x1b[31mred\r\u202e"
ESCAPED = "evil\\x1b]0;pwned\\x07\\x1b[31mred\\r\\u202e"
ESCAPED_ONE_LINE = "evil\\x1b]0;pwned\\x07\\x1b[31mred \\u202e"  # in a message: \r is a space


def test_printable_escapes_control_characters_and_stray_bytes_of_file_names() -> None:
    assert printable(HOSTILE) == ESCAPED
    assert printable("tab\there\nnext") == "tab\\there\\nnext"
    assert printable(os.fsdecode(b"episode-\xff.mcap")) == "episode-\\xff.mcap"
    assert printable(Path(os.fsdecode(b"/logs/\xfe\xff"))) == "/logs/\\xfe\\xff"
    plain = "episode-3.mcap: 2 steps, ünïcode and spaces ok"
    assert printable(plain) == plain
    assert one_line("a\n  b\x1b[0m") == "a b\\x1b[0m"


def _hostile_episode(path: Path) -> None:
    """An MCAP file `knotlog info` accepts as an episode (metadata, the step channel), with
    a channel and schema whose names hold escape sequences."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="knotlog", library="test")
        step_schema = writer.register_schema("knotlog.StepResult", "protobuf", b"")
        writer.register_channel("/step/result", "protobuf", step_schema)
        evil_schema = writer.register_schema(f"schema-{HOSTILE}", "jsonschema", b"{}")
        channel = writer.register_channel(f"/topic-{HOSTILE}", "json", evil_schema)
        writer.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        writer.add_metadata("episode", {"schema_version": "1", "simulator": HOSTILE})
        writer.finish()  # type: ignore[no-untyped-call]


def test_info_escapes_channel_schema_and_metadata_text(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "episode-0.mcap"
    _hostile_episode(path)
    run = knotlog(capsys, "info", str(path))
    assert run.code == 0, run.err
    assert "\x1b" not in run.out and "\x07" not in run.out and "\r" not in run.out
    assert f"/topic-{ESCAPED}" in run.out and f"schema-{ESCAPED}" in run.out
    assert ESCAPED in next(line for line in run.out.splitlines() if "recorded" in line)


def test_index_warnings_and_query_tables_escape_what_the_files_hold(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    with open(logs / "other.mcap", "wb") as f:  # not an episode: its channels are quoted
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema(f"schema-{HOSTILE}", "jsonschema", b"{}")
        channel = writer.register_channel(f"/topic-{HOSTILE}", "json", schema)
        writer.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        writer.finish()  # type: ignore[no-untyped-call]
    index = knotlog(capsys, "index", str(logs))
    assert index.code == 0
    assert "\x1b" not in index.err and f"/topic-{ESCAPED_ONE_LINE}" in index.err
    assert index.err.count("\n") == 1
    db = str(logs / "index.duckdb")
    table = knotlog(
        capsys, "query", "SELECT message, 'a\x1b[2Jb' AS \"x\x07\" FROM index_errors", "--db", db
    )
    assert table.code == 0, table.err
    assert "\x1b" not in table.out and "\x07" not in table.out
    assert f"/topic-{ESCAPED_ONE_LINE}" in table.out and "a\\x1b[2Jb" in table.out
    header = table.out.splitlines()[0]
    assert header.split()[-1] == "x\\x07"


def test_info_reports_each_bad_file_and_summarises_the_others(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = tmp_path / "episode-0.mcap"
    shutil.copyfile(recorded_one_worker / "episode-0.mcap", good)
    text, missing = tmp_path / "notes.mcap", tmp_path / "missing.mcap"
    text.write_text("not a log\n")
    run = knotlog(capsys, "info", str(text), str(good), str(missing))
    assert run.code == 1
    assert run.err.splitlines() == [
        f"knotlog: {text}: not an MCAP file (no MCAP magic at the start)",
        f"knotlog: {missing}: cannot open: No such file or directory",
    ]
    assert run.out.splitlines()[0] == str(good) and "topics" in run.out


def test_a_failed_write_to_standard_output_is_one_line_and_exit_1(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full here")
    copy_episodes(recorded_one_worker, tmp_path / "logs")
    assert knotlog(capsys, "index", str(tmp_path / "logs")).code == 0
    db = str(tmp_path / "logs" / "index.duckdb")
    with open("/dev/full", "w") as full:
        done = run_knotlog("query", "FROM steps", "--db", db, stdout=full, timeout=120)
    assert done.returncode == 1
    assert done.stderr == "knotlog: cannot write the output: No space left on device\n"
