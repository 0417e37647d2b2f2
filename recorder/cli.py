"""The `knotlog` program: one argparse parser with a subcommand per `Command`.

A command is a name, a help line, a function adding its arguments and a function running
it. Modules named in `COMMAND_MODULES` (for example the analysis package's) are imported
when the parser is built and each contributes its own `COMMANDS` sequence; keep their
top-level imports light (pybullet and open3d load slowly and print on import).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import ipaddress
import json
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, NoReturn, TypeVar

from recorder import __version__
from recorder.exceptions import KnotlogError
from recorder.progress import StepProgress, StepTally, add_progress_argument
from recorder.terminal import OutputError, guarded_stdout, one_line

if TYPE_CHECKING:
    from recorder.records import EpisodeSettings, StepRecord

PROG = "knotlog"
_N = TypeVar("_N", int, float)


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


COMMANDS: list[Command] = []  # built-in commands, in `knotlog --help` order
COMMAND_MODULES: tuple[str, ...] = (
    "analysis.commands",
    "analysis.model.commands",
    "analysis.review.commands",
)  # modules whose `COMMANDS` follow these, in this order


class KnotlogArgumentParser(argparse.ArgumentParser):
    """Reports a usage error as one line, `knotlog: error: ...`, and exits with status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{PROG}: error: {one_line(message)}\n")


def warn(line: str) -> None:
    """`knotlog: warning: <line>` on stderr, on one line and safe to print."""
    print(f"{PROG}: warning: {one_line(line)}", file=sys.stderr, flush=True)


# -- argument types: each names the offending value in its message --------------------


def _checked(
    kind: Callable[[str], _N], ok: Callable[[_N], bool], expected: str
) -> Callable[[str], _N]:
    def parse(text: str) -> _N:
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


positive_int = _checked(int, lambda v: v > 0, "a positive integer")
non_negative_int = _checked(int, lambda v: v >= 0, "an integer >= 0")
unit_float = _checked(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")
non_negative_float = _checked(float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")
port_number = _checked(int, lambda v: 1 <= v <= 65535, "a port number in 1..65535")


def ip_address(text: str) -> str:
    """An IPv4 or IPv6 address (`--bind`), in its normal form."""
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an IP address such as 127.0.0.1, got {text!r}"
        ) from None


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argument type: an integer in [low, high]."""
    return _checked(int, lambda v: low <= v <= high, f"an integer in [{low}, {high}]")


def float_in(low: float, high: float) -> Callable[[str], float]:
    """An argument type: a finite number in [low, high]."""
    return _checked(
        float, lambda v: math.isfinite(v) and low <= v <= high, f"a number in [{low:g}, {high:g}]"
    )


# -- the simulator, imported on first use ------------------------------------------------


@contextlib.contextmanager
def simulator_import() -> Iterator[None]:
    """Wrap imports of simulator modules: a missing module becomes a `KnotlogError`, and
    what C code writes to fd 2 meanwhile (pybullet's build banner) is hidden."""
    quiet = "pybullet" not in sys.modules
    if quiet:
        sys.stderr.flush()
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
    try:
        yield
    except ImportError as e:
        raise KnotlogError(f"cannot load the simulator: {e}") from e
    finally:
        if quiet:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)


def iter_episodes(
    base_seed: int, settings: EpisodeSettings, *, steps: int | None, episodes: int | None
) -> Iterator[tuple[int, Iterator[StepRecord]]]:
    """`recorder.episode.iter_episodes`, imported on first use."""
    with simulator_import():
        from recorder.episode import iter_episodes as impl
    return impl(base_seed, settings, steps=steps, episodes=episodes)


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
DEFAULT_STEPS = 300


def table_row(values: Sequence[object]) -> str:
    cells = (
        f"{_table_cell(value):{align}{width}}"
        for value, (_, width, align) in zip(values, TABLE_COLUMNS, strict=True)
    )
    return "  ".join(cells).rstrip()


def _table_cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    return str(value) if value != "" else "-"


def add_episode_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that choose episodes and their settings (`simulate`, `record`)."""
    amount = parser.add_mutually_exclusive_group()
    amount.add_argument(
        "--steps",
        type=positive_int,
        metavar="N",
        help=f"run whole episodes until at least N steps (default: {DEFAULT_STEPS})",
    )
    amount.add_argument("--episodes", type=positive_int, metavar="N", help="run exactly N episodes")
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, metavar="S", help="base seed (default: 0)"
    )
    parser.add_argument(
        "--noise",
        type=unit_float,
        metavar="X",
        help="execution variation in [0, 1] (default: EpisodeSettings.noise)",
    )
    parser.add_argument(
        "--depth-noise",
        type=non_negative_float,
        metavar="M",
        help="depth noise std in metres at 1 m range (default: EpisodeSettings.depth_noise_m)",
    )
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        metavar="N",
        help="end each episode after N steps (default: EpisodeSettings.max_steps)",
    )


def episode_settings(args: argparse.Namespace) -> EpisodeSettings:
    """`EpisodeSettings` with the options of `add_episode_arguments` applied."""
    with simulator_import():
        from recorder.records import EpisodeSettings

    settings = EpisodeSettings()
    if args.noise is not None:
        settings = replace(settings, noise=args.noise)
    if args.depth_noise is not None:
        settings = replace(settings, depth_noise_m=args.depth_noise)
    if args.max_steps is not None:
        settings = replace(settings, max_steps=args.max_steps)
    return settings


def step_target(args: argparse.Namespace) -> int | None:
    """--steps, or the default when neither --steps nor --episodes was given."""
    steps: int | None = args.steps
    return DEFAULT_STEPS if steps is None and args.episodes is None else steps


def add_simulate_arguments(parser: argparse.ArgumentParser) -> None:
    add_episode_arguments(parser)
    parser.add_argument("--format", choices=("table", "jsonl"), default="table")
    add_progress_argument(parser)


def run_simulate(args: argparse.Namespace) -> int:
    settings = episode_settings(args)
    steps = step_target(args)
    jsonl = args.format == "jsonl"
    if not jsonl:
        print(table_row([name for name, _, _ in TABLE_COLUMNS]), flush=True)
    tally = StepTally()
    progress = StepProgress(
        tally, total_steps=steps, total_episodes=args.episodes, mode=args.progress
    )
    with progress:
        for _, records in iter_episodes(args.seed, settings, steps=steps, episodes=args.episodes):
            for record in records:
                fields = record.result.as_dict()
                line = json.dumps(fields) if jsonl else table_row(list(fields.values()))
                print(line, flush=True)
                tally.add(record.result)
                progress.refresh()
            tally.episodes += 1
            progress.refresh()
    summary = sys.stderr if jsonl else sys.stdout
    if not jsonl:
        print(file=summary)
    print("\n".join(tally.summary_lines()), file=summary, flush=True)
    return 0


COMMANDS.append(
    Command(
        "simulate",
        "run episodes and print each step's outcome, then a summary",
        add_simulate_arguments,
        run_simulate,
    )
)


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
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        metavar="K",
        help="worker processes, each recording whole episodes (default: 1)",
    )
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


def run_record(args: argparse.Namespace) -> int:
    from recorder.log.commands import record

    return record(args)


def add_info_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="episode files (.mcap)")


def run_info(args: argparse.Namespace) -> int:
    from recorder.log.commands import info

    return info(args)


COMMANDS.append(
    Command(
        "record",
        "record episodes to MCAP files, one per episode, with worker processes",
        add_record_arguments,
        run_record,
    )
)
COMMANDS.append(
    Command(
        "info",
        "summarise episode files: seed, steps and labels, topics, duration, size",
        add_info_arguments,
        run_info,
    )
)


# -- the parser and main -----------------------------------------------------------------


def _package_version() -> str:
    try:
        return version("knotlog")
    except PackageNotFoundError:
        return __version__


def all_commands() -> list[Command]:
    commands = list(COMMANDS)
    for module_name in COMMAND_MODULES:
        commands.extend(getattr(importlib.import_module(module_name), "COMMANDS", ()))
    return commands


def build_parser(commands: Sequence[Command] | None = None) -> KnotlogArgumentParser:
    parser = KnotlogArgumentParser(
        prog=PROG, description="Record and analyse simulated knot-tying episodes."
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {_package_version()}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=KnotlogArgumentParser
    )
    for command in all_commands() if commands is None else commands:
        command_parser = sub.add_parser(command.name, help=command.help, description=command.help)
        command.add_arguments(command_parser)
        command_parser.set_defaults(run_command=command.run)
    return parser


def _silence_stdout() -> None:
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def main(argv: list[str] | None = None) -> int:
    with guarded_stdout():
        try:
            return _parse_and_run(argv)
        except BrokenPipeError:  # e.g. `knotlog simulate --format jsonl | head`
            _silence_stdout()
            return 1
        except OutputError as e:  # e.g. `knotlog query ... > /dev/full`
            _silence_stdout()  # what is still buffered is not written at exit either
            print(f"{PROG}: cannot write the output: {e.strerror or e}", file=sys.stderr)
            return 1


def _parse_and_run(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # usage errors (2), --help and --version (0)
        return e.code if isinstance(e.code, int) else int(e.code is not None)
    run: Callable[[argparse.Namespace], int] = args.run_command
    try:
        code = run(args)
        sys.stdout.flush()  # a write that fails here is reported, not lost at exit
        return code
    except KnotlogError as e:
        print(f"{PROG}: {one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
