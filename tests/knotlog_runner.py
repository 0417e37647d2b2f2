"""How the tests run `knotlog`: in a new process (`run_knotlog`, or `start_knotlog` for
one the test watches and stops), or in this process with its output captured
(`knotlog`). Every test runs the program through these, as a user would: `python -m
knotlog ARGS` from the repository's folder."""

from __future__ import annotations

import resource
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import pytest

from knotlog.cli import main

REPO = Path(__file__).resolve().parents[1]
KNOTLOG = (sys.executable, "-m", "knotlog")  # the program, as `.venv/bin/knotlog` runs it
# The address space of a capped run: an input that makes knotlog allocate without bound
# then fails as MemoryError instead of swapping the machine.
MEMORY_CAP = 3 << 30


def run_knotlog(
    *args: str,
    timeout: float = 300,
    memory_cap: int | None = None,
    env: dict[str, str] | None = None,
    stdout: int | IO[Any] = subprocess.PIPE,
) -> subprocess.CompletedProcess[str]:
    """`knotlog ARGS` in a new process, to its end: its exit code and output as text.

    Parameters
    ----------
    timeout
        Seconds before the test fails instead of waiting on.
    memory_cap
        The process's address space in bytes (None: the machine's).
    env
        The process's whole environment (default: this process's).
    stdout
        Where its standard output goes (default: captured); stderr is always captured.
    """

    def cap() -> None:
        assert memory_cap is not None
        resource.setrlimit(resource.RLIMIT_AS, (memory_cap, memory_cap))

    return subprocess.run(
        [*KNOTLOG, *args],
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=env,
        timeout=timeout,
        check=False,
        preexec_fn=cap if memory_cap else None,
    )


def start_knotlog(
    *args: str,
    text: bool = True,
    stdout: int = subprocess.PIPE,
    env: dict[str, str] | None = None,
) -> subprocess.Popen[Any]:
    """`knotlog ARGS` started in a session of its own (as a shell job would be), for a
    test that reads it while it runs, or stops it; stderr is a pipe. `env`: the whole
    environment (default: this process's)."""
    return subprocess.Popen(
        [*KNOTLOG, *args],
        cwd=REPO,
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=text,
        env=env,
        start_new_session=True,
    )


@dataclass
class Run:
    code: int
    out: str
    err: str


def knotlog(capsys: pytest.CaptureFixture[str], *args: str) -> Run:
    """`knotlog ARGS` in this process (fast: no start-up), its output captured."""
    capsys.readouterr()
    code = main(list(args))
    captured = capsys.readouterr()
    return Run(code, captured.out, captured.err)
