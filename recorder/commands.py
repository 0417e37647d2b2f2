"""The recorder's commands: `knotlog simulate`, `knotlog record` and `knotlog info`.

Their top-level imports stay light (the simulator is imported when a command runs);
`knotlog.cli` registers `commands(open_guard=...)`, handing in what opens `--guard`'s model
file (the recorder reads no model: `knotlog.recorder.guard_options`).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

from knotlog.core.cli import Command, Example
from knotlog.core.cluster import add_ray_argument, add_workers_argument
from knotlog.core.progress import add_progress_argument
from knotlog.core.text_table import aligned
from knotlog.recorder.episode_options import (
    add_episode_arguments,
    episode_settings,
    step_target,
)
from knotlog.recorder.guard_options import GuardOpener, add_guard_arguments, open_guard
from knotlog.recorder.progress import StepProgress, StepTally
from knotlog.recorder.simulator_import import simulator_import

if TYPE_CHECKING:
    from knotlog.recorder.guard import GuardSpec
    from knotlog.recorder.records import StepRecord
    from knotlog.recorder.settings import EpisodeSettings


def iter_episodes(
    base_seed: int,
    settings: EpisodeSettings,
    *,
    steps: int | None,
    episodes: int | None,
    guard: GuardSpec | None = None,
) -> Iterator[tuple[int, Iterator[StepRecord]]]:
    """`knotlog.recorder.episode.iter_episodes`, imported on first use."""
    with simulator_import():
        from knotlog.recorder.episode import iter_episodes as impl
    return impl(base_seed, settings, steps=steps, episodes=episodes, guard=guard)


# -- knotlog simulate -------------------------------------------------------------------

# (field, width, alignment) of the table's columns; a longer value just widens its row.
TABLE_COLUMNS = (
    ("episode", 7, ">"),
    ("step", 4, ">"),
    ("attempted", 12, "<"),
    ("label", 12, "<"),
    ("reason", 14, "<"),
    ("crossings_before", 16, "<"),
    ("crossings_after", 15, "<"),
    ("overhand", 8, "<"),
)
# With --guard: the candidate that ran, the model's label for it, and its probability.
GUARD_COLUMNS = (
    ("guard_chosen", 12, ">"),
    ("guard_predicted", 15, "<"),
    ("guard_probability", 17, ">"),
)


def table_row(values: Sequence[object]) -> str:
    """One line of the table, its columns where the header's are (the guard's columns
    after the others when the row has them)."""
    columns = (*TABLE_COLUMNS, *GUARD_COLUMNS)[: len(values)]
    cells = [_table_cell(value) for value in values]
    right = [i for i, (_, _, align) in enumerate(columns) if align == ">"]
    (line,) = aligned([cells], right=right, min_widths=[width for _, width, _ in columns])
    return line


def _table_cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value) if value != "" else "-"


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    add_episode_arguments(parser)
    add_guard_arguments(parser)
    parser.add_argument(
        "--format",
        choices=("table", "jsonl"),
        default="table",
        help="table: aligned columns, then the summary; jsonl: one JSON object per step "
        f"({', '.join(name for name, _, _ in TABLE_COLUMNS)}), the summary on stderr "
        "(default: table)",
    )
    add_progress_argument(parser)


def run_simulate(args: argparse.Namespace, *, opener: GuardOpener) -> int:
    settings = episode_settings(args)
    steps = step_target(args)
    guard = open_guard(args, opener)
    jsonl = args.format == "jsonl"
    if not jsonl:
        columns = (*TABLE_COLUMNS, *(GUARD_COLUMNS if guard is not None else ()))
        print(table_row([name for name, _, _ in columns]), flush=True)
    tally = StepTally()
    progress = StepProgress(
        tally,
        total_steps=steps,
        total_episodes=args.episodes,
        max_steps=settings.max_steps,
        mode=args.progress,
    )
    with progress:
        for seed, records in iter_episodes(
            args.seed, settings, steps=steps, episodes=args.episodes, guard=guard
        ):
            for record in records:
                fields = record.result.as_dict()
                line = json.dumps(fields) if jsonl else table_row(list(fields.values()))
                print(line, flush=True)
                progress.step(record.result)
            progress.episode_done(seed)
    summary = sys.stderr if jsonl else sys.stdout
    if not jsonl:
        print(file=summary)
    print("\n".join(tally.summary_lines()), file=summary, flush=True)
    return 0


# -- knotlog record and knotlog info (recorder.log.commands runs them) ----------------

DEFAULT_OUT = "logs/default"


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"folder of the episode files (default: {DEFAULT_OUT})",
    )
    add_episode_arguments(parser)
    add_guard_arguments(parser)
    add_workers_argument(parser, what="worker processes, each recording whole episodes")
    add_ray_argument(parser, work="the episodes, one task each, files written here")
    parser.add_argument(
        "--images", action="store_true", help="also log the camera's colour and depth images"
    )
    existing = parser.add_mutually_exclusive_group()
    existing.add_argument(
        "--resume",
        action="store_true",
        help="complete the recording in a non-empty --out: keep finished episodes, "
        "discard .partial files",
    )
    existing.add_argument(
        "--overwrite", action="store_true", help="delete the episode files in --out first"
    )
    add_progress_argument(parser)


def run_record(args: argparse.Namespace, *, opener: GuardOpener) -> int:
    from knotlog.recorder.log.commands import record

    return record(args, guard=open_guard(args, opener))


def add_info_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="episode files (.mcap)")


def run_info(args: argparse.Namespace) -> int:
    from knotlog.recorder.log.commands import info

    return info(args)


def commands(*, open_guard: GuardOpener) -> list[Command]:
    """`simulate`, `record` and `info`, in `knotlog --help` order; `open_guard` turns
    `--guard`'s request into the guard (the program hands in `knotlog.guard`'s)."""
    return [
        Command(
            "simulate",
            "run episodes and print each step's outcome, then a summary",
            add_simulate_arguments,
            functools.partial(run_simulate, opener=open_guard),
            examples=(
                Example("knotlog simulate --episodes 2", "two episodes, a table of their steps"),
                Example(
                    "knotlog simulate --steps 50 --noise 0 --format jsonl",
                    "the nominal plans, one JSON object per step",
                ),
                Example(
                    "knotlog simulate --episodes 5 --guard logs/default/model-tsc.knotlog-model",
                    "the robot asks the TSC model which of 8 candidates to run, each step",
                ),
            ),
        ),
        Command(
            "record",
            "record episodes to MCAP files, one per episode, with worker processes",
            add_record_arguments,
            functools.partial(run_record, opener=open_guard),
            examples=(
                Example(
                    "knotlog record --steps 300 --workers 2 --resume",
                    f"the default dataset into {DEFAULT_OUT}, or what it still lacks",
                ),
                Example(
                    f"knotlog record --out {DEFAULT_OUT} --steps 300 --workers 2 --overwrite",
                    "record it again from the start, replacing its episode files",
                ),
                Example(
                    "knotlog record --out logs/guarded --episodes 20 --seed 7 "
                    "--guard logs/default/model-tsc.knotlog-model --candidates 4",
                    "twenty episodes of a robot guarded by the TSC model, 4 candidates a step",
                ),
            ),
        ),
        Command(
            "info",
            "summarise episode files: seed, steps and labels, topics, duration, size",
            add_info_arguments,
            run_info,
            examples=(
                Example(
                    f"knotlog info {DEFAULT_OUT}/episode-0.mcap", "the first episode's summary"
                ),
                Example(
                    f"knotlog info {DEFAULT_OUT}/*.mcap", "every episode of the default dataset"
                ),
            ),
        ),
    ]
