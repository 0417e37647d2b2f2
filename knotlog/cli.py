"""The `knotlog` program: one argparse parser with a subcommand per `Command`.

Every layer's commands are registered the same one way: each module in `COMMAND_MODULES`
holds a `COMMANDS` list, added here in this order (`knotlog --help` shows them so), after
the recorder's, which are made with what opens `--guard`'s model (`knotlog.guard`): the
recorder reads no model file, and this program is where the layers meet.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import PackageNotFoundError, version

from knotlog import __version__
from knotlog.analysis import commands as analysis_commands
from knotlog.analysis.model import commands as model_commands
from knotlog.analysis.review import commands as review_commands
from knotlog.core.cli import PROG, Command, Example, KnotlogArgumentParser
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import OutputError, guarded_stdout, one_line
from knotlog.guard import commands as guard_commands
from knotlog.recorder import commands as recorder_commands

COMMAND_MODULES = (analysis_commands, model_commands, review_commands, guard_commands)
# The start of the pipeline `just demo` runs; each command's --help has its own examples.
EXAMPLES = (
    Example("knotlog record --steps 300 --workers 2", "record 300 steps into logs/default"),
    Example("knotlog index", "index them into logs/default/index.duckdb"),
    Example('knotlog query "FROM label_counts"', "how many steps of each label"),
)


def _package_version() -> str:
    try:
        return version("knotlog")
    except PackageNotFoundError:
        return __version__


def all_commands() -> list[Command]:
    recorder = recorder_commands.commands(open_guard=guard_commands.open_guard)
    return [*recorder, *(command for module in COMMAND_MODULES for command in module.COMMANDS)]


def build_parser(commands: Sequence[Command] | None = None) -> KnotlogArgumentParser:
    parser = KnotlogArgumentParser(
        prog=PROG,
        description="Record and analyse simulated knot-tying episodes.",
        examples=EXAMPLES,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {_package_version()}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=KnotlogArgumentParser
    )
    for command in all_commands() if commands is None else commands:
        command_parser = sub.add_parser(
            command.name,
            help=command.help,
            description=command.help,
            examples=command.examples,
            notes=command.notes,
        )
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
    # The command line as given, for what a command records of how it was run (a report).
    args.command_line = (PROG, *(sys.argv[1:] if argv is None else argv))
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
