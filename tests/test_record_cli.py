"""`knotlog record` end to end, in subprocesses: the same files whatever --workers, the
--steps prefix with speculative workers, --overwrite, --resume, and Ctrl-C."""

from __future__ import annotations

import filecmp
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import SMALL_RECORDING
from knotlog_runner import run_knotlog, start_knotlog
from mcap.reader import NonSeekingReader, make_reader


def episode_names(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith("episode-"))


def payloads(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False)
        ]


def step_counts(out: Path) -> list[int]:
    counts = []
    for name in episode_names(out):
        with open(out / name, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None and summary.statistics is not None
        by_topic = {
            summary.channels[i].topic: n
            for i, n in summary.statistics.channel_message_counts.items()
        }
        counts.append(by_topic["/step/result"])
    return counts


def flushed_steps(path: Path) -> int:
    """Step results readable in a file being written (up to its last complete chunk)."""
    steps = 0
    try:
        with open(path, "rb") as f:
            for _, channel, _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                steps += channel.topic == "/step/result"
    except Exception:
        pass
    return steps


def test_the_files_and_payloads_do_not_depend_on_the_number_of_workers(
    recorded_one_worker: Path, recorded_two_workers: Path
) -> None:
    names = episode_names(recorded_one_worker)
    assert names == ["episode-0.mcap", "episode-1.mcap", "episode-2.mcap"]
    assert episode_names(recorded_two_workers) == names
    for name in names:
        one, two = recorded_one_worker / name, recorded_two_workers / name
        assert payloads(one) == payloads(two)
        assert filecmp.cmp(one, two, shallow=False), f"{name} differs byte for byte"


def test_a_non_empty_out_is_refused_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    done = run_knotlog("record", "--out", str(tmp_path), "--episodes", "1")
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.count("\n") == 1
    assert done.stderr.startswith(f"knotlog: --out {tmp_path} is not empty: pass --resume")
    assert os.listdir(tmp_path) == ["notes.txt"]


def test_resume_and_overwrite_exclude_each_other() -> None:
    done = run_knotlog("record", "--resume", "--overwrite")
    assert done.returncode == 2 and done.stderr.startswith("knotlog: error: ")


def test_steps_keep_the_seed_order_prefix_even_when_a_worker_ran_ahead(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    """--steps 1 with two workers starts episodes 0 and 1 together; once 0 holds a step,
    1 is past the prefix and is stopped and deleted. --overwrite replaces only episode
    files."""
    out = tmp_path / "logs"
    out.mkdir()
    (out / "notes.txt").write_text("kept")
    (out / "episode-7.mcap").write_bytes(b"stale")
    (out / "episode-0.mcap.partial").write_bytes(b"torn")
    args = [a for a in SMALL_RECORDING if a not in ("--episodes", "3")]
    done = run_knotlog(
        "record", "--out", str(out), "--steps", "1", "--workers", "2", "--overwrite", *args
    )
    assert done.returncode == 0, done.stderr
    counts = step_counts(recorded_one_worker)
    prefix = next(i for i in range(len(counts)) if sum(counts[: i + 1]) >= 1) + 1
    expected = [f"episode-{i}.mcap" for i in range(prefix)]
    assert episode_names(out) == expected
    assert sorted(os.listdir(out)) == sorted([*expected, "notes.txt"])
    for name in expected:
        assert filecmp.cmp(out / name, recorded_one_worker / name, shallow=False)
    assert f"files         {prefix} in {out}" in done.stdout


def copy_recording(source: Path, out: Path) -> Path:
    shutil.copytree(source, out)
    return out


def test_resume_drops_episodes_past_a_smaller_set_without_simulating(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    out = copy_recording(recorded_one_worker, tmp_path / "logs")
    (out / "episode-2.mcap.partial").write_bytes(b"torn")
    args = [a for a in SMALL_RECORDING if a != "3"]
    done = run_knotlog("record", "--out", str(out), "--resume", *args[:1], "2", *args[1:])
    assert done.returncode == 0, done.stderr
    assert episode_names(out) == ["episode-0.mcap", "episode-1.mcap"]
    assert "episodes      2" in done.stdout
    kept = sum(step_counts(recorded_one_worker)[:2])
    assert f"steps/s       0.00 (0 steps recorded now, {kept} resumed)" in done.stdout


def test_resume_refuses_files_recorded_with_other_settings(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    out = copy_recording(recorded_one_worker, tmp_path / "logs")
    done = run_knotlog("record", "--out", str(out), "--resume", *SMALL_RECORDING, "--noise", "0.1")
    assert done.returncode == 1 and done.stderr.count("\n") == 1
    assert "was recorded with other settings (episode_settings" in done.stderr
    assert done.stderr.rstrip().endswith("use --overwrite")
    other_base = [a if a != "0" else "1" for a in SMALL_RECORDING]
    done = run_knotlog("record", "--out", str(out), "--resume", *other_base)
    assert done.returncode == 1 and "belongs to base seed 0, not 1" in done.stderr


def start_recording(out: Path, *args: str) -> subprocess.Popen[bytes]:
    """`knotlog record` in its own process group (as a shell job would be)."""
    return start_knotlog("record", "--out", str(out), *args, text=False, stdout=subprocess.DEVNULL)


def wait_for(
    proc: subprocess.Popen[bytes], ready: Callable[[], bool], timeout_s: float = 180
) -> None:
    deadline = time.monotonic() + timeout_s
    while not ready():
        if proc.poll() is not None:
            pytest.fail(f"record ended (exit {proc.returncode}) before the moment to stop it")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("record never reached the moment to stop it")
        time.sleep(0.05)


def a_step_is_flushed(out: Path) -> bool:
    return any(flushed_steps(p) >= 1 for p in out.glob("*.partial"))


def test_ctrl_c_stops_cleanly_keeping_complete_files_only(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    out = tmp_path / "logs"
    proc = start_recording(out, "--workers", "2", *SMALL_RECORDING)
    wait_for(proc, lambda: a_step_is_flushed(out))
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.decode().splitlines()[-1] == "knotlog: interrupted"
    assert not list(out.glob("*.partial"))
    for path in out.glob("*.mcap"):
        assert filecmp.cmp(path, recorded_one_worker / path.name, shallow=False)


@pytest.mark.parametrize(
    ("args", "offending"),
    [
        (["--workers", "0"], "0"),
        (["--max-steps", "-2"], "-2"),
        (["--steps", "3", "--episodes", "2"], "--episodes"),
        (["--noise", "2"], "2"),
        (["--bogus"], "--bogus"),
    ],
)
def test_an_invalid_record_argument_exits_2_with_one_line_naming_it(
    args: list[str], offending: str
) -> None:
    done = run_knotlog("record", *args)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("knotlog: error: ")
    assert offending in done.stderr


def test_info_needs_a_file() -> None:
    done = run_knotlog("info")
    assert done.returncode == 2 and done.stderr.startswith("knotlog: error: ")
