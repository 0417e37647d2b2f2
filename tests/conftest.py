"""Shared fixtures: small real recordings made once per test session by `knotlog record`
(three short episodes with images, by one worker and by two), used by the MCAP and
record tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from knotlog_runner import run_knotlog

# A reduced but real setting: three episodes of at most two steps, with images.
SMALL_RECORDING = ("--episodes", "3", "--max-steps", "2", "--images", "--seed", "0")


def _record(out: Path, workers: int) -> Path:
    done = run_knotlog("record", "--out", str(out), "--workers", str(workers), *SMALL_RECORDING)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="session")
def recorded_one_worker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small recording, by one worker: a folder of three episode files."""
    return _record(tmp_path_factory.mktemp("w1") / "logs", 1)


@pytest.fixture(scope="session")
def recorded_two_workers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _record(tmp_path_factory.mktemp("w2") / "logs", 2)


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """After a long fuzz run (`just test-all`): how many inputs it tried, and its seed."""
    fuzz = sys.modules.get("fuzz_support")
    line = fuzz.summary() if fuzz is not None else None
    if line:
        terminalreporter.write_line(line)
