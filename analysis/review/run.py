"""What `knotlog review` does: read the episode (or the steps `--where` selects from the
index), find their predictions, stream them to the chosen sink, say what was written."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import rerun as rr

from knotlog.analysis import readonly_sql
from knotlog.analysis.review import (
    episode,
    guarded,
    output,
    predictions,
    recording,
    selection,
    serving,
    texts,
    verdicts,
)
from knotlog.analysis.review.blueprint import default_blueprint
from knotlog.core.cli import PROG, warn
from knotlog.core.errors import KnotlogError
from knotlog.core.progress import Status
from knotlog.core.terminal import printable
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

DEFAULT_DB = "logs/default/index.duckdb"
PLAYLIST_NAME = "review.rrd"  # the default --save of --where, next to the database


def _usage(line: str) -> int:
    print(f"{PROG}: error: {line}", file=sys.stderr, flush=True)
    return 2


def _sink(args: argparse.Namespace, default_path: Path) -> output.Sink | str:
    """The sink the options ask for, or a usage error's message."""
    ports = {"grpc_port": args.grpc_port, "web_port": args.web_port}
    if args.save is not None:
        return output.Sink("save", args.save, **ports)
    if args.serve:
        if args.grpc_port == args.web_port:
            return f"--grpc-port and --web-port are both {args.grpc_port}; give two ports"
        if not serving.is_loopback(args.bind):
            warn(
                f"--bind {args.bind}: the viewer and the recording are served beyond this "
                f"machine, to every host that can reach {serving.reached(args.bind)} on ports "
                f"{args.grpc_port} and {args.web_port}"
            )
        return output.Sink("serve", bind=args.bind, **ports)
    if args.spawn or output.has_display():
        if not output.has_display() and sys.platform.startswith("linux"):
            return "--spawn needs a display ($DISPLAY or $WAYLAND_DISPLAY); use --save or --serve"
        return output.Sink("spawn", **ports)
    return output.Sink("save", default_path, **ports)


def run(args: argparse.Namespace) -> int:
    if (args.episode is None) == (args.where is None):
        return _usage("give one EPISODE file, or --where COND to select steps from the index")
    what = args.where if args.where is not None else args.episode
    with Status(args.progress, f"review: reading {what} into a recording") as waiting:
        if args.where is not None:
            return _run_where(args, waiting)
        return _run_episode(args, waiting)


def _run_episode(args: argparse.Namespace, waiting: Status) -> int:
    path: Path = args.episode
    sink = _sink(args, path.with_suffix(".rrd"))
    if isinstance(sink, str):
        return _usage(sink)
    ep = episode.load(path)
    if ep.loss:
        warn(ep.loss)
    key, shown = ep.seed, None
    if args.db is not None:
        con = selection.connect(args.db)
        try:
            found = selection.episode_id_of(con, args.db, path)
            if found is None:
                warn(f"{path} is not in the index {args.db}; showing no predictions from it")
            else:
                key = found
                shown, note = predictions.from_index(con)
                if note:
                    warn(note)
        finally:
            con.close()
    if args.model is not None:
        shown = predictions.from_model(args.model, [(key, path)])
    with output.delivered(sink) as target:
        rec, served = output.open_recording(
            target,
            name=printable(f"episode {ep.seed} ({path.name})"),
            rec_id=output.recording_id("episode", ep.content_hash),
            blueprint=default_blueprint(guarded=_guarded(ep.steps)),
        )
        with serving.stopped_on_error(served):
            recording.log_episode(rec, ep, key=key, predictions=shown)
            _deliver(rec, target)
    labels = {(key, s.index): s.label for s in ep.steps}
    summary = (
        f"{_count(len(ep.steps), 'step')} of episode {ep.seed}"
        + _verdicts(shown, labels)
        + guarded.summary(ep.steps)
    )
    return _finish(rec, sink, served, summary, waiting)


def _run_where(args: argparse.Namespace, waiting: Status) -> int:
    db: Path = args.db if args.db is not None else Path(DEFAULT_DB)
    sink = _sink(args, db.parent / PLAYLIST_NAME)
    if isinstance(sink, str):
        return _usage(sink)
    con = selection.connect(db)
    try:
        chosen = selection.select(con, db, args.where)
        shown, note = predictions.from_index(con)
        kind, in_sample = predictions.DEFAULT_KIND, False
        if args.model is not None:
            kind, in_sample = predictions.trained_on(con, args.model)
        held_out = predictions.from_out_of_fold(con, kind)
    except readonly_sql.SqlError as e:
        print(f"{PROG}: {e}", file=sys.stderr, flush=True)
        return 2
    finally:
        con.close()
    if note:
        warn(note)
    if not chosen:
        raise KnotlogError(f"no indexed step matches {args.where!r}")
    episodes = _load_episodes(chosen)
    # What the verdicts are: out-of-fold when the index holds them, else the model's own.
    source = f"of the index's predictions table (no out-of-fold {kind} predictions)"
    if held_out is not None:
        shown, source = held_out.predictions, held_out.source
    elif args.model is not None:
        ids = {item.path: item.episode_id for item in chosen}
        shown = predictions.from_model(args.model, [(ids[p], p) for p in episodes])
        if in_sample:
            shown = predictions.marked(shown, "in-sample")
            source = "in-sample (the model's training steps)"
        else:
            source = "of the model"
    playlist = _playlist(chosen, episodes)
    parts = [f"{s.episode.content_hash}:{s.step.index}" for s in playlist]
    with output.delivered(sink) as target:
        rec, served = output.open_recording(
            target,
            name=printable(f"steps where {args.where}"),
            rec_id=output.recording_id("steps", args.where, *parts),
            blueprint=default_blueprint(
                playlist=True, guarded=_guarded([s.step for s in playlist])
            ),
        )
        at_ns = 0
        with serving.stopped_on_error(served):
            verdicts.log_styles(rec, [(s.key, s.step) for s in playlist], shown)
            for ordinal, s in enumerate(playlist):
                at_ns = recording.log_step(
                    rec,
                    s.episode,
                    s.step,
                    key=s.key,
                    predictions=shown,
                    at_ns=at_ns,
                    sequence=ordinal,
                )
            _deliver(rec, target)
    labels = {(s.key, s.step.index): s.step.label for s in playlist}
    summary = (
        f"{_count(len(playlist), 'step')} of {_count(len({s.key for s in playlist}), 'episode')} "
        f"where {args.where}"
        + _verdicts(shown, labels, source)
        + guarded.summary(s.step for s in playlist)
    )
    return _finish(rec, sink, served, summary, waiting)


@dataclass(frozen=True)
class _PlaylistStep:
    key: int  # the step's episode_id in the index
    episode: episode.Episode
    step: StepResult


def _load_episodes(chosen: Sequence[selection.SelectedStep]) -> dict[Path, episode.Episode]:
    """Each selected step's episode file, read once; one that cannot be read is a warning
    naming how many selected steps it takes with it."""
    episodes: dict[Path, episode.Episode] = {}
    failed: set[Path] = set()
    for item in chosen:
        if item.path in episodes or item.path in failed:
            continue
        try:
            episodes[item.path] = episode.load(item.path)
        except KnotlogError as e:
            failed.add(item.path)
            n = sum(1 for c in chosen if c.path == item.path)
            warn(f"{e}; skipping its {_count(n, 'selected step')}")
    return episodes


def _playlist(
    chosen: Sequence[selection.SelectedStep], episodes: dict[Path, episode.Episode]
) -> list[_PlaylistStep]:
    """The selected steps that could be read, in the selection's order."""
    playlist = []
    for item in chosen:
        ep = episodes.get(item.path)
        if ep is None:
            continue
        step = next((s for s in ep.steps if s.index == item.step), None)
        if step is None:
            warn(f"{item.path}: step {item.step} is not in the file (re-index it); skipping it")
            continue
        playlist.append(_PlaylistStep(item.episode_id, ep, step))
    if not playlist:
        raise KnotlogError(f"none of the {len(chosen)} selected steps could be read")
    return playlist


def _guarded(steps: Sequence[StepResult]) -> bool:
    return any(guarded.of(s) is not None for s in steps)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _verdicts(
    shown: texts.Predictions | None, labels: dict[tuple[int, int], str], source: str = ""
) -> str:
    if not shown:
        return ""
    right, wrong = texts.counts(shown, labels)
    which = f" {source}" if source else ""
    return f"; predictions{which}: {right} right, {wrong} wrong, {len(labels) - right - wrong} none"


def _deliver(rec: rr.RecordingStream, sink: output.Sink) -> None:
    """Everything to a file or the viewer (a served recording stays open: `_finish`)."""
    if sink.kind != "serve":
        output.close(rec, sink)


def _finish(
    rec: rr.RecordingStream,
    sink: output.Sink,
    served: serving.Served | None,
    summary: str,
    waiting: Status,
) -> int:
    waiting.stop()  # before the summary, and before serving, which runs until Ctrl-C
    if served is not None:
        print(printable(summary), flush=True)
        return serving.serve_until_interrupted(rec, served)
    if sink.kind == "save":
        assert sink.path is not None
        size = sink.path.stat().st_size
        print(printable(f"wrote {sink.path} ({size / 1e6:.1f} MB): {summary}"), flush=True)
    else:
        print(printable(f"sent to the rerun viewer: {summary}"), flush=True)
    return 0
