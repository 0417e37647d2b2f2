"""The episode writer on made-up steps (no physics): the `.partial` name while writing,
the atomic rename on completion, what an exception leaves, and log-time order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from knotlog.recorder.camera import Camera
from knotlog.recorder.executor import GripperSample, RopeSample
from knotlog.recorder.geometry import Pose
from knotlog.recorder.log.header import EpisodeHeader
from knotlog.recorder.log.writer import EpisodeWriter, partial_path
from knotlog.recorder.records import StepRecord, StepResult
from knotlog.schemas import topics

TICK_NS = 4_166_667


def fake_step(step: int) -> StepRecord:
    start = 1_000_000_000 + step * 500 * TICK_NS
    grippers = tuple(
        GripperSample(
            start + tick * 4 * TICK_NS,
            name,
            Pose((0.1 * tick, 0.0, 0.2)),
            0.05,
            tick > 2,
            (3, 4) if tick > 2 and name == "right" else (),
        )
        for tick in range(10)
        for name in ("left", "right")
    )
    rope = tuple(RopeSample(start + tick * 12 * TICK_NS, np.zeros((40, 3))) for tick in range(4))
    result = StepResult(
        0, step, "straighten", "straighten", "ok", "", "", False, start, start + 400 * TICK_NS
    )
    points = np.random.default_rng(step).random((50, 3), dtype=np.float32)
    return StepRecord(result, points, grippers, rope)


def header(*, images: bool = False) -> EpisodeHeader:
    return EpisodeHeader(
        seed=0,
        base_seed=0,
        index=0,
        images=images,
        camera=Camera.overhead(),
        simulator="pybullet test",
        platform={"numpy": "test"},
        episode_settings={"noise": 0.5},
        rope_params={},
        gripper_params={},
        physics_params={},
    )


def test_the_file_has_its_final_name_only_once_complete(tmp_path: Path) -> None:
    path = tmp_path / "episode-0.mcap"
    with EpisodeWriter(path, header=header()) as writer:
        for step in range(3):
            writer.write_step(fake_step(step))
            assert partial_path(path).exists() and not path.exists()
    assert path.exists() and not partial_path(path).exists()
    assert writer.bytes_written == path.stat().st_size
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert len(summary.chunk_indexes) == 4  # a chunk per step, then the episode info
        items = [(c.topic, m.log_time) for _, c, m in reader.iter_messages(log_time_order=False)]
    times = [t for _, t in items]
    assert times == sorted(times)  # written in log-time order
    counts = {topic: sum(1 for t, _ in items if t == topic) for topic, _ in items}
    assert counts["/tf/grippers"] == counts["/gripper/left/state"] == 30
    assert counts["/rope/links"] == 12 and counts["/step/result"] == 3
    assert counts["/episode"] == 1 and "/camera/color" not in counts


def test_an_exception_leaves_the_partial_with_its_flushed_steps(tmp_path: Path) -> None:
    path = tmp_path / "episode-0.mcap"
    with pytest.raises(RuntimeError), EpisodeWriter(path, header=header()) as writer:
        writer.write_step(fake_step(0))
        writer.write_step(fake_step(1))
        raise RuntimeError("the simulator crashed")
    assert not path.exists()
    steps = 0
    with open(partial_path(path), "rb") as f, pytest.raises(Exception):  # noqa: B017
        for _, channel, _ in NonSeekingReader(f).iter_messages(log_time_order=False):
            steps += channel.topic == topics.STEP_RESULT.name
    assert steps == 2


def test_a_second_recording_of_the_same_steps_is_byte_identical(tmp_path: Path) -> None:
    paths = [tmp_path / "a" / "episode-0.mcap", tmp_path / "b" / "episode-0.mcap"]
    for path in paths:
        path.parent.mkdir()
        with EpisodeWriter(path, header=header()) as writer:
            for step in range(2):
                writer.write_step(fake_step(step))
    assert paths[0].read_bytes() == paths[1].read_bytes()
