"""The guard's commands: `knotlog guard-study`; and `open_guard`, which the program hands
to `simulate` and `record` for `--guard`. Top-level imports stay light: the model, the
features and the simulator load when a command runs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from knotlog.core.cli import Command, Example
from knotlog.core.cluster import add_ray_argument, add_workers_argument
from knotlog.core.progress import add_progress_argument
from knotlog.recorder.episode_options import add_episode_arguments
from knotlog.recorder.guard_options import MAX_CANDIDATES

if TYPE_CHECKING:
    from knotlog.recorder.guard import GuardSpec
    from knotlog.recorder.guard_options import GuardRequest


def open_guard(request: GuardRequest) -> GuardSpec:
    """`knotlog.guard.opener.open_guard`, imported when `--guard` is given."""
    from knotlog.guard.opener import open_guard as impl

    return impl(request)


DEFAULT_OUT = "logs/guard-study"


def candidate_list(text: str) -> list[int]:
    """`--candidates 1,2,4,8`: each K in 1 .. MAX_CANDIDATES."""
    values = []
    for part in text.split(","):
        try:
            k = int(part)
        except ValueError:
            k = 0
        if not 1 <= k <= MAX_CANDIDATES:
            raise argparse.ArgumentTypeError(
                f"expected a comma-separated list of K in [1, {MAX_CANDIDATES}], got {text!r}"
            )
        values.append(k)
    return values


def add_study_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model",
        type=Path,
        action="append",
        required=True,
        metavar="FILE",
        help="a `knotlog train` model file, trained on other base seeds than --seed; "
        "repeat for each feature kind to compare",
    )
    add_episode_arguments(
        parser, episodes_help="the episodes of --seed every run holds (default: 200)"
    )
    parser.add_argument(
        "--candidates",
        type=candidate_list,
        default=[1, 2, 4, 8],
        metavar="K,K,...",
        help="the K to compare; K = 1 is the unguarded robot, scored (default: 1,2,4,8)",
    )
    parser.add_argument(
        "--out",
        default=DEFAULT_OUT,
        metavar="DIR",
        help="folder of the runs and the report; runs already there are completed, not "
        f"redone (default: {DEFAULT_OUT})",
    )
    add_workers_argument(parser, what="worker processes, each recording whole episodes")
    add_ray_argument(parser, work="the episodes, one task each")
    add_progress_argument(parser)


def run_study(args: argparse.Namespace) -> int:
    from knotlog.guard.study import run_study as impl

    return impl(args)


COMMANDS: list[Command] = [
    Command(
        "guard-study",
        "how many more knots a robot guarded by each model ties, against K candidates",
        add_study_arguments,
        run_study,
        examples=(
            Example(
                "knotlog guard-study --model logs/study/model-tsc.knotlog-model --seed 2 "
                "--episodes 200 --workers 2",
                "the TSC guard on 200 episodes it has not seen, K = 1, 2, 4, 8",
            ),
            Example(
                "knotlog guard-study --model logs/study/model-tsc.knotlog-model "
                "--model logs/study/model-traj.knotlog-model --seed 2 --candidates 1,8",
                "does the scene buy knots the trajectory alone does not?",
            ),
        ),
    )
]
