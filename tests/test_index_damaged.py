"""Damaged logs never stop `knotlog index`: a truncated file is indexed up to its last
complete chunk (`recovered`); the others get an `index_errors` row and a warning."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from index_support import copy_episodes, rewritten, rows
from knotlog_runner import knotlog
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import Writer


def _chunk_offsets(path: Path) -> list[int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [c.chunk_start_offset for c in summary.chunk_indexes]


def _readable_steps(path: Path) -> int:
    """Step results `NonSeekingReader` yields before it raises at the torn tail."""
    steps = 0
    with open(path, "rb") as f:
        try:
            for _, channel, _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                steps += channel.topic == "/step/result"
        except McapError:
            pass
    return steps


def _ros2_bag(path: Path) -> None:
    """An MCAP file as a ROS 2 bag is: ros2msg schema, cdr messages, no knotlog metadata."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/chatter", "cdr", schema)
        for i in range(5):
            data = b"\x00\x01\x00\x00" + (6).to_bytes(4, "little") + b"hello\x00"
            writer.add_message(channel, log_time=i, data=data, publish_time=i)
        writer.finish()  # type: ignore[no-untyped-call]


@pytest.fixture
def damaged(recorded_one_worker: Path, tmp_path: Path) -> Path:
    logs = tmp_path / "logs"
    good, cut, flipped = copy_episodes(recorded_one_worker, logs)[:3]
    data = cut.read_bytes()
    cut.write_bytes(data[: _chunk_offsets(cut)[-1] + 100])  # inside its last chunk
    flip = bytearray(flipped.read_bytes())
    flip[_chunk_offsets(flipped)[0] + 500] ^= 0xFF  # inside the first chunk's data
    flipped.write_bytes(bytes(flip))
    shutil.copyfile(good, logs / "header-only.mcap")
    (logs / "header-only.mcap").write_bytes(good.read_bytes()[:40])
    (logs / "notes.mcap").write_text("these are not the logs you are looking for\n")
    (logs / "empty.mcap").write_bytes(b"")
    _ros2_bag(logs / "ros2-bag.mcap")
    return logs


EXPECTED = {
    "episode-2.mcap": "crc",
    "header-only.mcap": "truncated",
    "notes.mcap": "not_mcap",
    "empty.mcap": "empty",
    "ros2-bag.mcap": "not_knotlog",
}


def test_every_kind_of_damage(damaged: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = knotlog(capsys, "index", str(damaged))
    assert run.code == 0, run.err
    db = damaged / "index.duckdb"
    warnings = run.err.splitlines()
    assert len(warnings) == len(EXPECTED)
    for name in EXPECTED:
        (line,) = [w for w in warnings if name in w]
        assert line.startswith("knotlog: warning: ") and "Traceback" not in line
    assert dict(rows(db, "SELECT path, kind FROM index_errors")) == EXPECTED
    assert all(message for (message,) in rows(db, "SELECT message FROM index_errors"))
    assert "channels: /chatter (std_msgs/msg/String)" in run.err
    assert rows(db, "SELECT path, status FROM episodes ORDER BY path") == [
        ("episode-0.mcap", "ok"),
        ("episode-1.mcap", "recovered"),
    ]
    recovered = _readable_steps(damaged / "episode-1.mcap")
    assert recovered > 0
    assert rows(db, "SELECT n_steps FROM episodes WHERE path = 'episode-1.mcap'") == [(recovered,)]
    assert rows(
        db, "SELECT count(*) FROM steps JOIN episodes USING (episode_id) WHERE status = 'recovered'"
    ) == [(recovered,)]
    assert "recovered  1" in run.out and f"errors     {len(EXPECTED)}" in run.out
    again = knotlog(capsys, "index", str(damaged), "--strict")
    assert again.code == 1 and again.err == ""  # known damage: not warned again
    assert f"errors     {len(EXPECTED)} ({len(EXPECTED)} unchanged)" in again.out


def test_a_file_that_goes_bad_loses_its_rows_and_comes_back_when_fixed(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    files = copy_episodes(recorded_one_worker, logs)
    path = files[0]
    good = path.read_bytes()
    db = logs / "index.duckdb"
    assert knotlog(capsys, "index", str(logs)).code == 0
    ((episode_id,),) = rows(db, f"SELECT episode_id FROM episodes WHERE path = '{path.name}'")
    bad = bytearray(good)
    bad[_chunk_offsets(path)[-1] + 60] ^= 0x01  # a late chunk: nothing of the file stays
    path.write_bytes(bytes(bad))
    run = knotlog(capsys, "index", str(logs), "--strict")
    assert run.code == 1 and run.err.count("\n") == 1
    for table in ("episodes", "steps", "trajectories", "channels"):
        assert rows(db, f"SELECT count(*) FROM {table} WHERE episode_id = {episode_id}") == [(0,)]
    assert rows(db, "SELECT path, kind FROM index_errors") == [(path.name, "crc")]
    path.write_bytes(good)
    assert knotlog(capsys, "index", str(logs), "--strict").code == 0
    assert rows(db, "SELECT count(*) FROM index_errors") == [(0,)]
    assert rows(db, "SELECT count(*) FROM episodes") == [(len(files),)]


def test_metadata_too_large_for_its_column_is_an_error_row_not_a_failed_run(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    logs = tmp_path / "logs"
    files = copy_episodes(recorded_one_worker, logs)
    files[0].write_bytes(
        rewritten(files[0].read_bytes(), metadata={"seed": "99999999999999999999999"})
    )
    run = knotlog(capsys, "index", str(logs))
    assert run.code == 0, run.err
    db = logs / "index.duckdb"
    assert rows(db, "SELECT path, kind FROM index_errors") == [(files[0].name, "corrupt")]
    assert "seed = 99999999999999999999999 is out of range" in run.err
    assert rows(db, "SELECT count(*) FROM episodes") == [(len(files) - 1,)]
