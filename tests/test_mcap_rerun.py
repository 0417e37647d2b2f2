"""A recorded episode opens in tools that know nothing of knotlog: rerun's own MCAP
converter turns its Foxglove messages into rerun archetypes."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

RERUN = Path(sys.executable).with_name("rerun")


@pytest.mark.skipif(not RERUN.exists() and shutil.which("rerun") is None, reason="no rerun CLI")
def test_rerun_converts_the_clouds_and_transforms_of_an_episode(
    recorded_one_worker: Path, tmp_path: Path
) -> None:
    rerun = str(RERUN) if RERUN.exists() else "rerun"
    episode = sorted(recorded_one_worker.glob("episode-*.mcap"))[0]
    rrd = tmp_path / "episode.rrd"
    subprocess.run(
        [rerun, "mcap", "convert", str(episode), "-o", str(rrd)], check=True, capture_output=True
    )
    subprocess.run([rerun, "rrd", "verify", str(rrd)], check=True, capture_output=True)
    printed = subprocess.run(
        [rerun, "rrd", "print", str(rrd)], check=True, capture_output=True, text=True
    ).stdout
    chunks = [line for line in printed.splitlines() if line.startswith("Chunk(")]

    def columns_of(topic: str) -> str:
        return " ".join(line for line in chunks if f" - {topic} - " in line)

    assert "Points3D:positions" in columns_of("/camera/points")
    assert "Points3D:positions" in columns_of("/rope/links")
    assert "Transform3D:translation" in columns_of("/tf/grippers")
    assert "Transform3D:translation" in columns_of("/tf/camera")
