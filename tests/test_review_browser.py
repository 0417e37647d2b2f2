"""The review's default blueprint in a real browser: `knotlog review EPISODE --model MODEL
--serve` on 127.0.0.1, rerun's web viewer loaded in headless Chromium (SwiftShader, WebGL2)
driven over the DevTools protocol, and the screenshot's 3D view checked for the rope.

The 3D view is found by its plain background (`blueprint.SCENE_BACKGROUND`: the rows and
columns mostly of that colour), and the rope
by its colour (`recording.ROPE_COLOUR`, the link points and the centreline) inside the
middle half of that view. Set KNOTLOG_SCREENSHOT=FILE to keep the last screenshot."""

from __future__ import annotations

import io
import os
import queue
import shutil
import signal
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from browser_support import chromium, headless_page
from index_support import copy_episodes
from knotlog_runner import start_knotlog
from numpy.typing import NDArray
from PIL import Image  # matplotlib's dependency

from knotlog.analysis.review.blueprint import SCENE_BACKGROUND
from knotlog.analysis.review.recording import ROPE_COLOUR
from knotlog.cli import main

pytestmark = pytest.mark.slow
STREAM_TIMEOUT_S = 120.0  # the viewer starts and the recording streams in 15-60 s here
BACKGROUND_TOLERANCE, ROPE_TOLERANCE = 4, 30  # per channel, 0-255
ROPE_PIXELS = 40  # enough to be the rope, not a stray anti-aliased edge


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _near(
    image: NDArray[np.int16], colour: tuple[int, int, int], tolerance: int
) -> NDArray[np.bool_]:
    return np.all(np.abs(image - np.array(colour, np.int16)) <= tolerance, axis=-1)


@dataclass(frozen=True)
class SceneView:
    """Where the 3D view is in a screenshot (its background's bounding box, pixels), and
    how many rope-coloured pixels its middle half holds."""

    left: int
    top: int
    right: int
    bottom: int
    rope_pixels: int

    @property
    def area(self) -> int:
        return (self.right - self.left) * (self.bottom - self.top)


def scene_view(png: bytes) -> SceneView | None:
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.int16)
    background = _near(image, SCENE_BACKGROUND, BACKGROUND_TOLERANCE)
    # The view: the columns and rows mostly of its background (a stray pixel of that
    # colour elsewhere does not widen it).
    xs = np.flatnonzero(background.mean(axis=0) > 0.3)
    ys = np.flatnonzero(background.mean(axis=1) > 0.3)
    if not len(xs) or not len(ys):
        return None
    left, right, top, bottom = int(xs[0]), int(xs[-1]), int(ys[0]), int(ys[-1])
    w, h = right - left, bottom - top
    middle = image[top + h // 4 : bottom - h // 4, left + w // 4 : right - w // 4]
    rope = int(_near(middle, ROPE_COLOUR, ROPE_TOLERANCE).sum())
    return SceneView(left, top, right, bottom, rope)


@pytest.fixture
def served_review(recorded_one_worker: Path, tmp_path: Path) -> Iterator[str]:
    """`knotlog review EPISODE --model MODEL --serve` on free ports, MODEL trained on the
    recording's trajectory features (the cheap ones), so the strip and the confidence plot
    have predictions; the viewer's URL while it serves."""
    logs = tmp_path / "logs"
    copy_episodes(recorded_one_worker, logs)
    db, model = logs / "index.duckdb", tmp_path / "traj.knotlog-model"
    assert main(["index", str(logs), "--progress", "never"]) == 0
    assert main(["features", "--db", str(db), "--kind", "traj", "--progress", "never"]) == 0
    train = ["train", "--db", str(db), "--features", "traj", "--C", "1", "--out", str(model)]
    assert main([*train, "--progress", "never"]) == 0
    episode = sorted(logs.glob("episode-*.mcap"))[0]
    ports = ("--grpc-port", str(_free_port()), "--web-port", str(_free_port()))
    process = start_knotlog("review", str(episode), "--model", str(model), "--serve", *ports)
    lines: queue.Queue[str] = queue.Queue()
    stdout = process.stdout
    assert stdout is not None
    threading.Thread(target=lambda: [lines.put(t) for t in stdout], daemon=True).start()
    try:
        while True:
            line = lines.get(timeout=60)
            if line.startswith("serving the rerun web viewer at "):
                break
        yield line.split(" at ", 1)[1].strip()
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
            try:
                process.wait(timeout=30)
            except Exception:
                os.killpg(process.pid, signal.SIGKILL)
        process.communicate(timeout=30)


def test_the_served_reviews_3d_view_shows_the_rope_in_its_middle_in_headless_chromium(
    served_review: str, tmp_path: Path
) -> None:
    program = chromium()
    if program is None:
        pytest.skip(
            "no chromium on PATH or at /usr/bin/chromium (Debian: apt-get install chromium)"
        )
    found: SceneView | None = None
    png = b""
    with headless_page(program, width=1600, height=1000) as page:
        page.call("Page.navigate", url=served_review)
        deadline = time.monotonic() + STREAM_TIMEOUT_S
        while time.monotonic() < deadline:
            time.sleep(5)
            png = page.screenshot()
            found = scene_view(png)
            if found is not None and found.rope_pixels >= ROPE_PIXELS:
                break
    shot = tmp_path / "review.png"
    shot.write_bytes(png)
    if os.environ.get("KNOTLOG_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["KNOTLOG_SCREENSHOT"])
    assert found is not None, f"no 3D view with the scene's background in {shot}"
    assert found.area > 0.15 * 1600 * 800, f"the 3D view is too small: {found} ({shot})"
    assert found.rope_pixels >= ROPE_PIXELS, f"no rope in the 3D view's middle: {found} ({shot})"
