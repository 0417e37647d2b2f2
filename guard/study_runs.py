"""The runs of `guard-study`, each a folder of episode files under the study's folder:
`unguarded/` (the scripted robot: K = 1 for every model, byte for byte), and
`<kind>-k<K>/` for each model and each K > 1. A run is recorded with `--resume`
semantics, so a study that was interrupted, or asked for more K, records only what it
lacks; `timing.json` beside the files adds up the wall time and the steps recorded."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from knotlog.core.output_files import write_text
from knotlog.core.progress import ProgressMode
from knotlog.recorder.guard import GuardSpec
from knotlog.recorder.log import dataset
from knotlog.recorder.log.commands import RecordRun, record_run
from knotlog.recorder.log.recording import RecordConfig
from knotlog.recorder.settings import EpisodeSettings

if TYPE_CHECKING:
    from knotlog.core.cluster import RaySession

UNGUARDED = "unguarded"
TIMING_FILE = "timing.json"


@dataclass(frozen=True)
class StudyRun:
    name: str  # its folder: "unguarded" or "<kind>-k<K>"
    kind: str | None  # the model's feature kind; None: unguarded
    candidates: int
    guard: GuardSpec | None

    @classmethod
    def unguarded(cls) -> StudyRun:
        return cls(UNGUARDED, None, 1, None)

    @classmethod
    def guarded(cls, guard: GuardSpec) -> StudyRun:
        name = f"{guard.model_kind}-k{guard.candidates}"
        return cls(name, guard.model_kind, guard.candidates, guard)


@dataclass(frozen=True)
class Timing:
    """Wall time spent recording a run's episodes, and the steps recorded in it."""

    wall_s: float = 0.0
    steps: int = 0
    workers: int = 0  # of the last recording that added steps

    @property
    def s_per_step(self) -> float | None:
        return self.wall_s / self.steps if self.steps else None


def read_timing(folder: Path) -> Timing:
    try:
        data = json.loads((folder / TIMING_FILE).read_text())
        return Timing(float(data["wall_s"]), int(data["steps"]), int(data["workers"]))
    except (OSError, ValueError, KeyError, TypeError):
        return Timing()


def recorded_steps(folder: Path) -> int:
    from knotlog.schemas import topics
    from knotlog.schemas.episode_file import EpisodeFile, step_results

    total = 0
    for path in dataset.episode_files(folder).values():
        with EpisodeFile.open(path, finished=True) as log:
            total += len(step_results(log.columns([topics.STEP_RESULT])))
    return total


def record(
    run: StudyRun,
    out: Path,
    *,
    base_seed: int,
    episodes: int,
    settings: EpisodeSettings,
    workers: int,
    session: RaySession | None,
    progress: ProgressMode,
) -> Timing:
    """Record what `run` lacks of its `episodes` episodes; its timing after."""
    folder = out / run.name
    before = recorded_steps(folder) if folder.exists() else 0
    config = RecordConfig(folder, base_seed, settings, guard=run.guard)
    how = RecordRun(steps=None, episodes=episodes, workers=workers, resume=True, progress=progress)
    start = time.perf_counter()
    record_run(config, how, session=session)
    wall_s = time.perf_counter() - start
    added = recorded_steps(folder) - before
    timing = read_timing(folder)
    if added > 0:
        timing = Timing(timing.wall_s + wall_s, timing.steps + added, workers)
        text = json.dumps(timing.__dict__, sort_keys=True, indent=1) + "\n"
        write_text(folder / TIMING_FILE, text)
    return timing
