"""kill -9 of a recording, for real: the process group (main process and workers) gets
SIGKILL mid-episode. Every file under its final name must be complete, a `.partial`
must still hold its flushed steps, and `--resume` must complete the set with the same
content as an uninterrupted recording."""

from __future__ import annotations

import filecmp
import os
import signal
import time
from pathlib import Path

from conftest import SMALL_RECORDING
from knotlog_runner import run_knotlog
from mcap.reader import make_reader
from test_record_cli import episode_names, flushed_steps, start_recording, wait_for


def test_sigkill_leaves_complete_files_and_resume_completes_the_set(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    out = tmp_path / "logs"
    proc = start_recording(out, "--workers", "2", *SMALL_RECORDING)

    def mid_recording() -> bool:  # one episode finished, another with a flushed step
        partial_steps = [flushed_steps(p) for p in out.glob("*.partial")]
        return bool(list(out.glob("*.mcap"))) and any(n >= 1 for n in partial_steps)

    # The moment must still hold when the kill lands: the group is frozen (SIGSTOP),
    # the moment checked again, and only then killed; otherwise it runs on.
    while True:
        wait_for(proc, mid_recording)
        os.killpg(proc.pid, signal.SIGSTOP)
        if mid_recording():
            break
        os.killpg(proc.pid, signal.SIGCONT)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 10  # the workers die with the group
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        raise AssertionError("workers outlived SIGKILL of their process group")

    finished = sorted(out.glob("*.mcap"))
    assert finished
    for path in finished:  # complete: summary, indexes, CRCs; and the same as uninterrupted
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            assert reader.get_summary() is not None
            assert sum(1 for _ in reader.iter_messages()) > 0
        assert filecmp.cmp(path, recorded_one_worker / path.name, shallow=False)
    partials = sorted(out.glob("*.partial"))  # their complete chunks still read back
    assert partials and max(flushed_steps(p) for p in partials) >= 1

    done = run_knotlog("record", "--out", str(out), "--resume", "--workers", "2", *SMALL_RECORDING)
    assert done.returncode == 0, done.stderr
    assert not list(out.glob("*.partial"))
    assert episode_names(out) == episode_names(recorded_one_worker)
    for name in episode_names(out):
        assert filecmp.cmp(out / name, recorded_one_worker / name, shallow=False)
    for path in finished:  # finished files were kept, not recorded again
        assert os.stat(path).st_mtime_ns <= os.stat(out / path.name).st_mtime_ns
