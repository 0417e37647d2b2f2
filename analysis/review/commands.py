"""`knotlog review`, added to the `knotlog` program through `knotlog.cli.COMMAND_MODULES`.

Top-level imports stay light: rerun, DuckDB and the MCAP reading load when it runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from knotlog.core.cli import Command, Example, ip_address, port_number
from knotlog.core.progress import add_progress_argument

DEFAULT_DB = "logs/default/index.duckdb"
GRPC_PORT, WEB_PORT = 9876, 9090


def add_review_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "episode", nargs="?", type=Path, metavar="EPISODE", help="an episode file (.mcap)"
    )
    parser.add_argument(
        "--db",
        type=Path,
        metavar="FILE",
        help=f"the index: where --where selects steps (default: {DEFAULT_DB}); with EPISODE, "
        "where its predictions are looked up",
    )
    parser.add_argument(
        "--where",
        metavar="COND",
        help="replay every indexed step for which this SQL condition on the steps table holds, "
        "e.g. \"label = 'failure'\", one after another in one recording. COND is one SQL "
        "expression (subqueries that read the index included), never a statement; it runs on "
        "a read-only connection that reads no file outside the index",
    )
    parser.add_argument(
        "--model", type=Path, metavar="FILE", help="show this model's prediction for each step"
    )
    sink = parser.add_mutually_exclusive_group()
    sink.add_argument(
        "--save",
        type=Path,
        metavar="FILE",
        help="write the recording to FILE (.rrd); the default without a display, to EPISODE "
        "with .rrd for .mcap (episode-3.mcap -> episode-3.rrd), or for --where to review.rrd "
        "next to the index",
    )
    sink.add_argument(
        "--serve",
        action="store_true",
        help="serve rerun's web viewer (on --web-port) and the recording (on --grpc-port) "
        "at --bind's address, 127.0.0.1 by default: this machine only; print the viewer's "
        "URL and serve until Ctrl-C",
    )
    sink.add_argument(
        "--spawn", action="store_true", help="spawn the native viewer (the default on a display)"
    )
    parser.add_argument(
        "--grpc-port",
        type=port_number,
        default=GRPC_PORT,
        metavar="N",
        help=f"--serve's data port, the recording's (default: {GRPC_PORT})",
    )
    parser.add_argument(
        "--web-port",
        type=port_number,
        default=WEB_PORT,
        metavar="N",
        help=f"--serve's web port, the viewer's (default: {WEB_PORT})",
    )
    parser.add_argument(
        "--bind",
        type=ip_address,
        default="127.0.0.1",
        metavar="ADDRESS",
        help="the address --serve listens on (default: 127.0.0.1, this machine only); "
        "0.0.0.0 or :: serves every host that can reach this one, with a warning",
    )
    add_progress_argument(parser)


def run_review(args: argparse.Namespace) -> int:
    with _rerun_logging_off():
        from knotlog.analysis.review.run import run

    return run(args)


@contextlib.contextmanager
def _rerun_logging_off() -> Iterator[None]:
    """rerun's own log lines off, unless RUST_LOG asks for them: rerun reads RUST_LOG once,
    on import, and logs a failed write (a full disk) in several lines of its own besides
    the error knotlog reports in one. The environment is restored after the import, so a
    spawned viewer logs as it always does."""
    if "RUST_LOG" in os.environ:
        yield
        return
    os.environ["RUST_LOG"] = "off"
    try:
        yield
    finally:
        del os.environ["RUST_LOG"]


COMMANDS: list[Command] = [
    Command(
        "review",
        "show an episode, or the indexed steps an SQL condition selects, in rerun",
        add_review_arguments,
        run_review,
        examples=(
            Example(
                "knotlog review logs/default/episode-3.mcap --save logs/default/episode-3.rrd",
                "episode 3 into a recording; open it with rerun logs/default/episode-3.rrd",
            ),
            Example(
                "knotlog review logs/default/episode-3.mcap --serve",
                f"the same in rerun's web viewer, at http://localhost:{WEB_PORT}",
            ),
            Example(
                "knotlog review --where \"label = 'failure'\" --save logs/default/failures.rrd",
                "every failed step of the index, one after another, in one recording",
            ),
        ),
    ),
]
