"""`knotlog info`: the summary of an episode file, and one-line errors (exit 1) for what
is not a finished knotlog episode."""

from __future__ import annotations

import platform
import shutil
from importlib import metadata
from pathlib import Path

import pytest
from index_support import not_knotlog_mcap

from knotlog import cli


def info(capsys: pytest.CaptureFixture[str], *files: Path) -> tuple[int, str, str]:
    code = cli.main(["info", *map(str, files)])
    out, err = capsys.readouterr()
    return code, out, err


def test_info_summarises_seed_steps_topics_duration_and_size(
    recorded_one_worker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = recorded_one_worker / "episode-1.mcap"
    code, out, err = info(capsys, path)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == str(path)
    assert lines[1].split()[:2] == ["seed", "1"] and "base seed 0, index 1" in lines[1]
    assert "schema 1" in out and "images yes" in out
    assert "of simulation time" in out and (" kB, " in out or " MB, " in out)
    steps = next(line for line in lines if line.strip().startswith("steps "))
    n_steps = int(steps.split()[1])
    table = lines[lines.index(steps) + 1 : lines.index("  topics")]
    assert table[0].split()[:3] == ["step", "attempted", "label"]
    assert [row.split()[0] for row in table[1:]] == [str(i) for i in range(n_steps)]
    assert all(row.split()[2] in (row.split()[1], "failure") for row in table[1:])
    topic_rows = {line.split()[0]: line.split() for line in lines[lines.index("  topics") + 2 :]}
    assert len(topic_rows) == 12
    assert topic_rows["/step/result"][2] == str(n_steps)
    assert topic_rows["/tf/grippers"][-2:] == ["60.0", "Hz"]
    assert topic_rows["/rope/links"][-2:] == ["20.0", "Hz"]


def test_info_shows_the_platform_in_one_line(
    recorded_one_worker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = info(capsys, recorded_one_worker / "episode-0.mcap")
    assert code == 0
    (line,) = [line for line in out.splitlines() if line.startswith("  platform  ")]
    assert f"numpy {metadata.version('numpy')}, scipy {metadata.version('scipy')}" in line
    assert f"open3d {metadata.version('open3d')}, pybullet {metadata.version('pybullet')}" in line
    assert f"{platform.machine()}, SIMD " in line and ", BLAS " in line


def test_info_takes_several_files(
    recorded_one_worker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = sorted(recorded_one_worker.glob("*.mcap"))
    code, out, _ = info(capsys, *files)
    assert code == 0
    assert [line for line in out.splitlines() if line.startswith("/")] == list(map(str, files))


def one_line_error(code: int, out: str, err: str) -> str:
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith("knotlog: "), err
    return err


def test_a_truncated_file_is_a_one_line_error_saying_what_is_left(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = (recorded_one_worker / "episode-0.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 3 // 4])
    err = one_line_error(*info(capsys, cut))
    assert err.startswith(f"knotlog: {cut}: truncated or unfinished MCAP file (no footer; ")
    assert "complete step" in err
    cut.write_bytes(data[:-1])
    assert "truncated" in one_line_error(*info(capsys, cut))


def test_a_non_mcap_or_empty_or_missing_file_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = tmp_path / "README.md"
    text.write_text("# not a log\n" * 10)
    no_magic = "not an MCAP file (no MCAP magic at the start)"
    assert one_line_error(*info(capsys, text)) == f"knotlog: {text}: {no_magic}\n"
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert one_line_error(*info(capsys, empty)) == f"knotlog: {empty}: empty file\n"
    missing = tmp_path / "missing.mcap"
    assert "cannot open" in one_line_error(*info(capsys, missing))


def test_an_mcap_that_is_not_a_knotlog_episode_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = tmp_path / "other.mcap"
    other.write_bytes(not_knotlog_mcap())
    err = one_line_error(*info(capsys, other))
    assert err == (
        f"knotlog: {other}: MCAP file that is not a knotlog episode (no 'episode' metadata "
        "and /step/result channel; channels: /chatter (demo))\n"
    )


def test_a_corrupt_chunk_is_a_one_line_error(
    recorded_one_worker: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.mcap"
    shutil.copy(recorded_one_worker / "episode-0.mcap", bad)
    data = bytearray(bad.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside a chunk (the images make chunks most of the file)
    bad.write_bytes(bytes(data))
    assert "CRC mismatch in the data section" in one_line_error(*info(capsys, bad))
