"""Recording one episode to its file: the episode's header (what the `episode` metadata
says) and the loop that writes each finished step as `run_episode` yields it.

Runs in a worker process (`knotlog.recorder.log.workers`) or in-process (benchmarks, tests).
The simulator is imported on first use, so the main process can hold a `RecordConfig`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path
from typing import TYPE_CHECKING

from knotlog.recorder.log.header import EpisodeHeader
from knotlog.recorder.log.platform_info import platform_info
from knotlog.recorder.log.writer import EpisodeWriter
from knotlog.schemas import topics

if TYPE_CHECKING:
    from knotlog.recorder.guard import GuardSpec
    from knotlog.recorder.records import StepResult
    from knotlog.recorder.settings import EpisodeSettings


@dataclass(frozen=True)
class RecordConfig:
    """What every episode of one `knotlog record` run shares (picklable, for workers)."""

    out: Path
    base_seed: int
    settings: EpisodeSettings
    images: bool = False
    fsync: bool = True
    guard: GuardSpec | None = None  # --guard: the model the robot asks before it moves


@dataclass(frozen=True)
class EpisodeDone:
    index: int
    seed: int
    steps: int
    bytes_written: int


def episode_header(config: RecordConfig, index: int) -> EpisodeHeader:
    """The header of episode `index`: the parameters `run_episode` runs it with.

    `run_episode` builds its world and camera from these classes' defaults."""
    from knotlog.recorder.camera import Camera
    from knotlog.recorder.episode import episode_seed
    from knotlog.recorder.gripper import GripperParams
    from knotlog.recorder.rope import RopeParams
    from knotlog.recorder.world import PhysicsParams

    return EpisodeHeader(
        seed=episode_seed(config.base_seed, index),
        base_seed=config.base_seed,
        index=index,
        images=config.images,
        camera=Camera.overhead(),
        simulator=f"pybullet {version('pybullet')}",
        platform=platform_info(),
        episode_settings=asdict(config.settings),
        rope_params=asdict(RopeParams()),
        gripper_params=asdict(GripperParams()),
        physics_params=asdict(PhysicsParams()),
        guard=config.guard.metadata() if config.guard is not None else None,
    )


def episode_path(config: RecordConfig, seed: int) -> Path:
    return config.out / topics.episode_file_name(seed)


def record_episode(
    config: RecordConfig,
    index: int,
    *,
    on_step: Callable[[StepResult], None] | None = None,
) -> EpisodeDone:
    """Run episode `index` and write it to `<out>/episode-<seed>.mcap` (via `.partial`)."""
    from knotlog.recorder.episode import run_episode

    header = episode_header(config, index)
    writer = EpisodeWriter(episode_path(config, header.seed), header=header, fsync=config.fsync)
    steps = 0
    run = run_episode(header.seed, config.settings, images=config.images, guard=config.guard)
    with writer:
        for record in run:
            writer.write_step(record)  # flushed: at most the next step is lost
            steps += 1
            if on_step is not None:
                on_step(record.result)
        writer.end_reason = run.stop_reason or ""
    return EpisodeDone(index, header.seed, steps, writer.bytes_written)
