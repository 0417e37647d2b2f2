"""The options of a guarded robot, shared by `simulate` and `record`: `--guard MODEL
--candidates K [--threshold P]`, and what the program turns them into.

The recorder reads no model file: `--guard` is a `GuardRequest`, which a `GuardOpener`
handed in by the program (`knotlog.cli` passes `knotlog.guard.opener.open_guard`) turns
into the `GuardSpec` the episodes run with, or refuses in one line.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from knotlog.core.cli import int_in, unit_float
from knotlog.core.errors import KnotlogError

if TYPE_CHECKING:
    from knotlog.recorder.guard import GuardSpec

MAX_CANDIDATES = 64  # K; the guard's cost grows with K: docs/performance.md (bench/guard.py)


@dataclass(frozen=True)
class GuardRequest:
    """What `--guard`, `--candidates` and `--threshold` ask for."""

    model: Path
    candidates: int
    threshold: float | None


class GuardOpener(Protocol):
    """Turns a request into the guard, or raises a one-line `KnotlogError`."""

    def __call__(self, request: GuardRequest) -> GuardSpec: ...


def add_guard_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("guarded execution (docs/guard.md)")
    group.add_argument(
        "--guard",
        type=Path,
        metavar="MODEL",
        help="before each step, ask this `knotlog train` model file which of the "
        "candidate trajectories will accomplish the primitive, and run the likeliest",
    )
    group.add_argument(
        "--candidates",
        type=int_in(1, MAX_CANDIDATES),
        metavar="K",
        help="candidate trajectories drawn per step, all before any runs; 1 runs the "
        "unguarded robot's own plan (default with --guard: 8)",
    )
    group.add_argument(
        "--threshold",
        type=unit_float,
        metavar="P",
        help="give up the episode (stop reason guard_gave_up) when no candidate's "
        "probability of accomplishing the primitive reaches P (default: never)",
    )


DEFAULT_CANDIDATES = 8


def guard_request(args: argparse.Namespace) -> GuardRequest | None:
    """The request of `add_guard_arguments`'s options; None without `--guard`."""
    if args.guard is None:
        for option, value in (("--candidates", args.candidates), ("--threshold", args.threshold)):
            if value is not None:
                raise KnotlogError(f"{option} needs --guard MODEL")
        return None
    candidates = args.candidates if args.candidates is not None else DEFAULT_CANDIDATES
    return GuardRequest(Path(args.guard), candidates, args.threshold)


def open_guard(args: argparse.Namespace, opener: GuardOpener) -> GuardSpec | None:
    """The guard the options ask for, opened (the model read and checked) now, before
    any episode runs; None without `--guard`."""
    request = guard_request(args)
    return opener(request) if request is not None else None
