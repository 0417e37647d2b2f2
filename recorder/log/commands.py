"""What `knotlog record` and `knotlog info` do (their options: `knotlog.recorder.commands`)."""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from knotlog.core.cli import PROG
from knotlog.core.progress import ProgressMode
from knotlog.core.terminal import one_line, printable
from knotlog.core.text_table import aligned
from knotlog.recorder.episode_options import episode_settings, step_target
from knotlog.recorder.log import dataset, platform_info
from knotlog.recorder.log.dispatch import EpisodePool, record_scheduled
from knotlog.recorder.log.recording import EpisodeDone, RecordConfig
from knotlog.recorder.log.schedule import Schedule
from knotlog.recorder.progress import StepProgress, StepTally
from knotlog.recorder.simulator_import import simulator_import
from knotlog.schemas import topics
from knotlog.schemas.episode_file import (
    EpisodeFile,
    EpisodeFileError,
    episode_infos,
    step_results,
)
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult as StepResultMessage
from knotlog.schemas.labels import LABEL_FAILURE
from knotlog.schemas.topic_summaries import TopicSummary, topic_summaries

if TYPE_CHECKING:
    from knotlog.core.cluster import RaySession
    from knotlog.recorder.guard import GuardSpec
    from knotlog.recorder.records import StepResult


def _outcome(message: StepResultMessage) -> StepResult:
    from knotlog.recorder.records import StepResult

    return StepResult(
        episode=message.episode_seed,
        step=message.index,
        attempted=message.attempted,
        label=message.label,
        reason=message.reason,
        crossings_before=message.crossings_before,
        crossings_after=message.crossings_after,
        overhand=message.overhand,
        start_time_ns=message.start_time_ns,
        end_time_ns=message.end_time_ns,
    )


# -- knotlog record ----------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class RecordRun:
    """How one recording runs: how much, on how many workers, over what is in `out`."""

    steps: int | None
    episodes: int | None
    workers: int = 1
    resume: bool = False
    overwrite: bool = False
    progress: ProgressMode = "auto"


def record(args: argparse.Namespace, *, guard: GuardSpec | None = None) -> int:
    """`knotlog record`; its robot guarded by `guard` when given (`--guard`)."""
    out = Path(args.out)
    config = RecordConfig(out, args.seed, episode_settings(args), images=args.images, guard=guard)
    run = RecordRun(
        steps=step_target(args),
        episodes=args.episodes,
        workers=args.workers or 1,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=args.progress,
    )
    if args.ray is None:
        return record_run(config, run, session=None)
    from knotlog.core.cluster import ray_session

    dataset.refuse(out, resume=args.resume, overwrite=args.overwrite)  # before Ray starts
    with ray_session(args.ray, local_cpus=args.workers, progress=args.progress) as session:
        return record_run(config, run, session=session)


def _expected_metadata(config: RecordConfig, session: RaySession | None) -> dict[str, str]:
    """The `episode` metadata this recording writes: `--resume` checks files against it."""
    if session is not None:
        from knotlog.recorder.log.ray_workers import worker_metadata

        return worker_metadata(session, config)
    from knotlog.recorder.log.recording import episode_header

    with simulator_import():
        return episode_header(config, 0).metadata()


def _pool(config: RecordConfig, *, workers: int, session: RaySession | None) -> EpisodePool:
    """`workers` local processes, or Ray tasks when `--ray` gave a session (as many in
    flight as its CPUs: a local instance's are `--workers`)."""
    if session is None:
        from knotlog.recorder.log.workers import Pool

        return Pool(config, workers)
    from knotlog.recorder.log.ray_workers import RayPool

    return RayPool(session, config)


def record_run(config: RecordConfig, run: RecordRun, *, session: RaySession | None) -> int:
    """Record `config`'s episodes as `run` says, on `session` when given, and print the
    summary (`knotlog record`, and each run of `knotlog guard-study`)."""
    out, steps = config.out, run.steps
    dataset.prepare(out, resume=run.resume, overwrite=run.overwrite)
    results: dict[int, list[StepResult]] = {}
    if run.resume and dataset.episode_files(out):
        expected = _expected_metadata(config, session)
        found = dataset.finished_episodes(
            out, base_seed=config.base_seed, expected_metadata=expected
        )
        results = {i: [_outcome(m) for m in found[i]] for i in found}
    schedule = Schedule(
        steps=steps, episodes=run.episodes, finished={i: len(r) for i, r in results.items()}
    )
    tally = StepTally()
    resumed = set(results)
    for index in sorted(results):
        for result in results[index]:
            tally.add(result)
        tally.episodes += 1
    tally.resumed_steps = tally.steps
    running: dict[int, list[StepResult]] = defaultdict(list)
    progress = StepProgress(
        tally,
        total_steps=steps,
        total_episodes=run.episodes,
        max_steps=config.settings.max_steps,
        mode=run.progress,
        description="recording",
    )

    def on_step(index: int, result: StepResult) -> None:
        running[index].append(result)
        progress.step(result)

    def on_done(done: EpisodeDone) -> None:
        results[done.index] = running.pop(done.index, [])
        progress.episode_done(done.seed)

    try:
        with progress:
            pool = _pool(config, workers=run.workers, session=session)
            last = record_scheduled(schedule, pool, on_step=on_step, on_done=on_done)
    finally:
        dataset.remove_partials(out)  # an interrupted episode; complete files stay
    dataset.remove_beyond(out, base_seed=config.base_seed, last_index=last)
    kept = StepTally(started=tally.started)
    for index in range(last + 1):
        for result in results[index]:
            kept.add(result)
        kept.episodes += 1
        kept.resumed_steps += len(results[index]) if index in resumed else 0
    files = dataset.episode_files(out)
    size = sum(path.stat().st_size for path in files.values())
    print("\n".join(kept.summary_lines()))
    print(f"files         {len(files)} in {out} ({_size(size)})", flush=True)
    return 0


# -- knotlog info ------------------------------------------------------------------------


def info(args: argparse.Namespace) -> int:
    """Each file's summary; a file that cannot be read is one line on stderr and the
    others are still summarised (exit status 1 when any failed)."""
    shown = failed = 0
    for name in args.files:
        try:
            with EpisodeFile.open(name, finished=True) as episode:
                lines = describe(episode)
        except EpisodeFileError as e:
            print(f"{PROG}: {one_line(e)}", file=sys.stderr, flush=True)
            failed += 1
            continue
        if shown:
            print()
        print("\n".join(map(printable, lines)), flush=True)  # the file's words, escaped
        shown += 1
    return 1 if failed else 0


def describe(log: EpisodeFile) -> list[str]:
    meta = log.metadata
    columns = log.columns([topics.STEP_RESULT, topics.EPISODE_INFO])
    results = step_results(columns)
    failures = sum(r.label == LABEL_FAILURE for r in results)
    knot = "yes" if results and results[-1].overhand else "no"
    infos = episode_infos(columns)
    episode = infos[-1] if infos else None
    ended = f", ended: {episode.end_reason}" if episode is not None and episode.end_reason else ""
    statistics = log.statistics(columns)
    start_ns, end_ns = statistics.start_ns, statistics.end_ns
    duration_ns = end_ns - start_ns
    lines = [
        str(log.path),
        f"  seed      {meta.get('seed', '?')} (base seed {meta.get('base_seed', '?')}, "
        f"index {meta.get('index', '?')})",
        f"  recorded  knotlog {meta.get('software_version', '?')}, schema "
        f"{meta.get('schema_version', '?')}, {meta.get('simulator', '?')}, "
        f"images {'yes' if meta.get('images') == 'true' else 'no'}",
        f"  platform  {platform_info.describe(meta.get('platform'))}",
        f"  duration  {_seconds(duration_ns)} of simulation time "
        f"({_seconds(start_ns)} to {_seconds(end_ns)})",
        f"  size      {_size(log.size_bytes)}, {len(log.mcap.chunks)} chunks, "
        f"{statistics.messages:,} messages",
        f"  steps     {len(results)} ({failures} failed), knot tied: {knot}{ended}",
    ]
    guarded = "guard" in meta
    if guarded:
        lines.append(f"  guard     {_guard(meta['guard'])}")
    header = ("step", "attempted", "label", "reason", "crossings", "time")
    rows: list[tuple[str, ...]] = [(*header, "guard: ran, p") if guarded else header]
    for r in results:
        crossings = f"{r.crossings_before or '-'} -> {r.crossings_after or '-'}"
        span = f"{_seconds(r.start_time_ns)} - {_seconds(r.end_time_ns)}"
        texts = (r.attempted, r.label, r.reason, crossings)  # the file's words: escaped
        row = (str(r.index), *map(printable, texts), span)
        if guarded:
            choice = f"{r.guard.chosen}, {r.guard.probability:.3f}" if r.HasField("guard") else "-"
            row = (*row, choice)
        rows.append(row)
    lines += aligned(rows, indent=4, right=(0,))
    lines.append("  topics")
    rows = [("topic", "schema", "messages", "rate", "while active")]
    rows += [_topic_row(t, duration_ns) for t in topic_summaries(log)]
    lines += aligned(rows, indent=4, right=(2, 3, 4))
    return lines


def _guard(text: str) -> str:
    """The `guard` metadata in a few words: the model's kind and hash, K, the threshold."""
    try:
        guard = json.loads(text)
        threshold = guard["threshold"]
        kind, sha256 = (printable(str(guard[k])) for k in ("model_kind", "model_sha256"))
        line = f"{kind} model {sha256[:16]}, K = {int(guard['candidates'])}"
    except (ValueError, KeyError, TypeError):
        return printable(text)
    return line + (f", gives up below {float(threshold):g}" if threshold is not None else "")


def _topic_row(t: TopicSummary, duration_ns: int) -> tuple[str, ...]:
    rate = f"{t.messages / (duration_ns * 1e-9):.2f} Hz" if duration_ns > 0 else "-"
    active = "-"
    if t.median_period_ns:
        active = f"{1e9 / t.median_period_ns:.1f} Hz"
    return (printable(t.topic), printable(t.schema), f"{t.messages:,}", rate, active)


def _seconds(ns: int) -> str:
    return f"{ns * 1e-9:.3f} s"


def _size(n_bytes: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.1f} {unit}"
    return f"{n_bytes} B"


assert topics.STEP_RESULT.schema == StepResultMessage.DESCRIPTOR.full_name
