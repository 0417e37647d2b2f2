"""`knotlog guard-study`: how many more knots a guarded robot ties.

The models (each a `knotlog train` file) were trained on episodes of other base seeds;
the study runs the same `--episodes` episodes of `--seed`, unguarded and guarded by each
model with each K of `--candidates`, then reports per model and K (`study_results`) as
`report.md`, `report.json` and a figure in `--out`. Every run is a folder of ordinary
episode files (`study_runs`), recorded with `--resume`: run the study again with more K
or more models and it records only what it lacks.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from collections.abc import Iterator
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from knotlog.analysis.model.modelfile import load
from knotlog.core.errors import KnotlogError
from knotlog.core.output_files import write_text
from knotlog.guard import study_plots, study_report
from knotlog.guard.opener import open_guard
from knotlog.guard.scorer import ModelScorer
from knotlog.guard.study_results import (
    Row,
    compare_to_k1,
    load_run,
    logged_verdicts,
    picked,
    row,
    scored_verdicts,
)
from knotlog.guard.study_runs import StudyRun, Timing, read_timing, record
from knotlog.recorder.episode_options import episode_settings
from knotlog.recorder.guard_options import GuardRequest

if TYPE_CHECKING:
    from knotlog.core.cluster import RaySession
    from knotlog.recorder.guard import GuardSpec

DEFAULT_EPISODES = 200
DEFAULT_CANDIDATES = (1, 2, 4, 8)


def _models(paths: list[Path], base_seed: int) -> list[tuple[Path, Any]]:
    """The model files, loaded; refused when two share a kind, or when one was trained on
    episodes of the study's base seed."""
    models: list[tuple[Path, Any]] = []
    kinds: dict[str, Path] = {}
    for path in paths:
        model = load(path)
        if model.kind in kinds:
            raise KnotlogError(
                f"{path} and {kinds[model.kind]} are both {model.kind} models: "
                "give one model per feature kind"
            )
        kinds[model.kind] = path
        seeds = model.training.get("base_seeds")
        if isinstance(seeds, list) and base_seed in seeds:
            raise KnotlogError(
                f"{path} was trained on episodes of base seed {base_seed}: give --seed S "
                "of episodes it has not seen"
            )
        models.append((path, model))
    return models


def _guards(models: list[tuple[Path, Any]], candidates: list[int]) -> list[GuardSpec]:
    # Each model file read and checked once; its guards differ only in K.
    opened = [open_guard(GuardRequest(path, 1, None)) for path, _ in models]
    return [replace(guard, candidates=k) for guard in opened for k in candidates if k > 1]


@contextlib.contextmanager
def _session(args: argparse.Namespace) -> Iterator[RaySession | None]:
    if args.ray is None:
        yield None
        return
    from knotlog.core.cluster import ray_session

    with ray_session(args.ray, local_cpus=args.workers, progress=args.progress) as session:
        yield session


def run_study(args: argparse.Namespace) -> int:
    episodes = args.episodes or DEFAULT_EPISODES
    candidates = sorted(set(args.candidates))
    settings = episode_settings(args)
    out = Path(args.out)
    models = _models(list(args.model), args.seed)
    guards = _guards(models, candidates)  # every model checked before anything runs
    runs = [StudyRun.unguarded(), *(StudyRun.guarded(g) for g in guards)]
    with _session(args) as session:
        for run in runs:
            print(f"run           {run.name} ({out / run.name})", flush=True)
            record(
                run,
                out,
                base_seed=args.seed,
                episodes=episodes,
                settings=settings,
                workers=args.workers or 1,
                session=session,
                progress=args.progress,
            )
    rows = _rows(out, runs, models, episodes)
    study = {
        "base_seed": args.seed,
        "episodes": episodes,
        "candidates": candidates,
        "settings": asdict(settings),
        "models": [
            {
                "kind": model.kind,
                "path": str(path),
                "sha256": model.sha256,
                "n_steps": model.training.get("n_steps"),
                "base_seeds": model.training.get("base_seeds", []),
            }
            for path, model in models
        ],
        "command": " ".join(getattr(args, "command_line", ())),
    }
    study_report.write_json(out / "report.json", study, rows)
    study_plots.figure(rows, out / study_report.FIGURE)
    write_text(out / "report.md", study_report.markdown(study, rows))
    for r in rows:
        ratio = r.against_k1
        against = ""
        if ratio is not None and math.isfinite(ratio.estimate):
            against = f", x{ratio.estimate:.2f} of K=1 [{ratio.low:.2f}, {ratio.high:.2f}]"
        print(
            f"{r.kind:<6} K={r.candidates:<2} knots/episode {r.knots_per_episode.estimate:.3f} "
            f"[{r.knots_per_episode.low:.3f}, {r.knots_per_episode.high:.3f}]{against}",
            flush=True,
        )
    print(f"report        {out / 'report.md'}", flush=True)
    return 0


def _rows(
    out: Path, runs: list[StudyRun], models: list[tuple[Path, Any]], episodes: int
) -> list[Row]:
    unguarded = runs[0]
    base = load_run(out, unguarded, episodes)
    base_timing = read_timing(out / unguarded.name)
    rows = []
    for _, model in models:
        verdicts, scoring_s = scored_verdicts(base, ModelScorer(model))
        per_step = base_timing.s_per_step
        timing = Timing(
            (per_step + scoring_s) * base_timing.steps if per_step is not None else 0.0,
            base_timing.steps,
            base_timing.workers,
        )
        k1 = row(model.kind, 1, unguarded, base, verdicts, timing=timing)
        k1.timing_note = "the unguarded run's wall time per step plus the model's scoring"
        rows.append(k1)
        for run in runs[1:]:
            if run.kind != model.kind:
                continue
            episodes_of_run = load_run(out, run, episodes)
            timed = read_timing(out / run.name)
            r = row(
                model.kind,
                run.candidates,
                run,
                episodes_of_run,
                logged_verdicts(episodes_of_run),
                timing=timed,
            )
            r.timing_note = "the guarded run's wall time per step" if timed.steps else "not timed"
            r.picked = picked(episodes_of_run, base)
            rows.append(r)
    compare_to_k1(rows)
    return rows
