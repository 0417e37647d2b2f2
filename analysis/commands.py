"""The analysis package's commands, `knotlog index`, `knotlog query`, `knotlog
features` and `knotlog evaluate`, added to the `knotlog` program through
`knotlog.cli.COMMAND_MODULES`.

Top-level imports stay light: DuckDB, Arrow, the indexer and the feature code load when a
command runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate.settings import (
    MAX_PERMUTATIONS,
    MAX_REPEATS,
    MAX_SEED,
    MAX_WORKERS,
    PROTOCOLS,
)
from knotlog.analysis.learn import solvers
from knotlog.core.cli import PROG, Command, Example, int_in, positive_int, warn
from knotlog.core.cluster import add_ray_argument, add_workers_argument
from knotlog.core.errors import KnotlogError
from knotlog.core.progress import Status, add_progress_argument
from knotlog.core.terminal import located, one_line

DEFAULT_LOGDIR = "logs/default"
DB_NAME = "index.duckdb"
DEFAULT_QUERY_DB = f"{DEFAULT_LOGDIR}/{DB_NAME}"


def add_db_argument(parser: argparse.ArgumentParser, what: str = "the index database") -> None:
    """`--db FILE`, defaulting to the default dataset's index."""
    parser.add_argument(
        "--db",
        type=Path,
        default=Path(DEFAULT_QUERY_DB),
        metavar="FILE",
        help=f"{what} (default: {DEFAULT_QUERY_DB})",
    )


def add_format_argument(parser: argparse.ArgumentParser, *, summary: str = "") -> None:
    """`--format {table,csv,json}` of the commands whose rows `query.write` prints;
    `summary`: where the lines after the rows go, when not with them."""
    parser.add_argument(
        "--format",
        choices=("table", "csv", "json"),
        default="table",
        help="table: aligned columns for a terminal; csv: a header line, then one line per "
        f"row; json: an array of objects, one per row{summary} (default: table)",
    )


def add_index_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "logdirs",
        nargs="*",
        metavar="LOGDIR",
        help=f"folders searched recursively for .mcap files, or files (default: {DEFAULT_LOGDIR})",
    )
    parser.add_argument(
        "--db",
        type=Path,
        metavar="FILE",
        help=f"the index database (default: <first LOGDIR>/{DB_NAME})",
    )
    parser.add_argument(
        "--clouds",
        action="store_true",
        help="also store each step's scene cloud as points (the clouds table)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        metavar="K",
        help="processes reading files (used from 64 files on; default: 1)",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit with status 1 when any file could not be indexed or any link was not followed",
    )
    add_progress_argument(parser)


def run_index(args: argparse.Namespace) -> int:
    with Status(args.progress, "index: starting"):  # DuckDB and the decoders: a second
        from knotlog.analysis.index import indexer

    roots = [Path(p) for p in args.logdirs] or [Path(DEFAULT_LOGDIR)]
    if not args.logdirs and not roots[0].exists():
        raise KnotlogError(
            f"no folder {located(roots[0])}, the default LOGDIR; name the folders of the "
            "episode files: knotlog index LOGDIR ... [--db FILE]"
        )
    db_path: Path = args.db or (roots[0] if not roots[0].is_file() else roots[0].parent) / DB_NAME
    report = indexer.index(roots, db_path, clouds=args.clouds, progress=args.progress, warn=warn)
    print("\n".join(indexer.summary_lines(report, db_path)), flush=True)
    failed = len(report.errors) + report.unchanged_errors + len(report.links)
    return 1 if args.strict and failed else 0


def add_query_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "sql",
        metavar="SQL",
        help="SQL that only reads: SELECT (also FROM-first, WITH, SHOW, DESCRIBE, SUMMARIZE), "
        "CALL, EXPLAIN [ANALYZE] of a SELECT, and the read-only PRAGMAs show_tables, "
        "table_info, database_size, ... (a refusal lists them all); anything else (COPY, "
        "ATTACH, IMPORT/EXPORT DATABASE, SET, CREATE, INSTALL/LOAD, ...) is refused. The "
        "index is opened read-only with its settings locked, and without --allow-files no "
        "file outside it can be read",
    )
    add_db_argument(parser, "the index database")
    add_format_argument(parser)
    parser.add_argument(
        "--allow-files",
        action="store_true",
        help="let read_csv, read_parquet, read_json, glob, ... read local files (off by "
        "default); nothing is written even then",
    )


def run_query(args: argparse.Namespace) -> int:
    from knotlog.analysis import query, readonly_sql

    con = readonly_sql.connect(args.db, allow_files=args.allow_files)
    try:
        hint = "" if args.allow_files else query.FILES_HINT
        names, rows = query.run(con, args.sql, files_hint=hint)
    except readonly_sql.SqlError as e:
        print(f"{PROG}: {one_line(e)}", file=sys.stderr)
        return 2
    finally:
        con.close()
    query.write(names, rows, args.format)
    return 0


def _kinds(text: str) -> list[str]:
    known = feature_kinds.names()
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in known]
    if unknown or not kinds:
        raise argparse.ArgumentTypeError(
            f"unknown feature kind {', '.join(unknown) or '(none)'}; choose from " + ",".join(known)
        )
    return list(dict.fromkeys(kinds))


def _kinds_help() -> str:
    return f"comma-separated feature sets: {', '.join(feature_kinds.names())} (default: all)"


def _param(text: str) -> tuple[str, str, Any]:
    name, sep, value = text.partition("=")
    kind, dot, param = name.partition(".")
    known = feature_kinds.names()
    if not sep or not dot or kind not in known or not param:
        raise argparse.ArgumentTypeError(
            f"expected KIND.NAME=VALUE (KIND one of {', '.join(known)}): {text!r}"
        )
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value  # a bare string, e.g. tsc.pooling=max
    return kind, param, parsed


def add_features_arguments(parser: argparse.ArgumentParser) -> None:
    add_db_argument(parser, "the index database")
    parser.add_argument(
        "--kind",
        type=_kinds,
        default=list(feature_kinds.names()),
        metavar="KINDS",
        help=_kinds_help(),
    )
    parser.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="KIND.NAME=VALUE",
        help="a transformer parameter, VALUE as JSON (e.g. tsc.T=5, tsc.pooling=max); repeatable",
    )
    add_workers_argument(parser, what="processes computing features, one episode at a time each")
    add_ray_argument(parser, work="the features of batches of steps")
    add_progress_argument(parser)


def run_features(args: argparse.Namespace) -> int:
    # Loading the feature code and planning take seconds before there is a step to count.
    with Status(args.progress, f"features: finding the steps of {args.db} to compute") as waiting:
        from knotlog.analysis.features.command import run_features as run

        return run(args, waiting=waiting)


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    add_db_argument(parser, "the index database with features")
    parser.add_argument(
        "--features",
        type=_kinds,  # every features kind is a feature set
        default=list(feature_kinds.names()),
        metavar="SETS",
        help=_kinds_help(),
    )
    parser.add_argument(
        "--protocol",
        choices=PROTOCOLS,
        default="all",
        help="paper: Table 1 only; nested: nested CV, paired test, permutation control and "
        "curves; all: both (default)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="where report.md, report.html, report.json and the figures go "
        "(default: <db folder>/report)",
    )
    parser.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=0,
        metavar="S",
        help=f"splits' seed, 0 to {MAX_SEED} (default: 0)",
    )
    parser.add_argument(
        "--repeats",
        type=int_in(1, MAX_REPEATS),
        default=4,
        metavar="R",
        help=f"repeats of the nested cross-validation's outer 5-fold, 1 to {MAX_REPEATS} "
        "(default: 4)",
    )
    parser.add_argument(
        "--permutations",
        type=int_in(1, MAX_PERMUTATIONS),
        default=2,
        metavar="P",
        help=f"label shuffles of the permutation control, 1 to {MAX_PERMUTATIONS} (default: 2)",
    )
    add_workers_argument(
        parser,
        what=f"processes fitting folds, 1 to {MAX_WORKERS}; results do not depend on it",
        kind=int_in(1, MAX_WORKERS),
    )
    add_solver_argument(parser, table_1=True)
    add_ray_argument(parser, work="the folds' fits (each with its grid search)")
    add_progress_argument(parser)


def add_solver_argument(parser: argparse.ArgumentParser, *, table_1: bool = False) -> None:
    """`--solver {auto,libsvm,liblinear}`, for `evaluate` (`table_1`: which says Table 1
    keeps LIBSVM) and `train`."""
    parser.add_argument(
        "--solver",
        choices=solvers.SOLVERS,
        default=solvers.AUTO,
        help="the SVMs' solver: libsvm, the paper's exact C-SVC (its cost grows faster than "
        "the square of the steps); liblinear, a linear SVM by dual coordinate descent on "
        "sparse features, cost linear in the steps, bias regularised; auto (default): "
        f"liblinear from {solvers.LIBLINEAR_FROM_STEPS} steps on"
        + (". Table 1's rows use libsvm unless liblinear is given" if table_1 else ""),
    )


def run_evaluate(args: argparse.Namespace) -> int:
    # Loading the evaluation code and the features take seconds before the first fit.
    with Status(args.progress, f"evaluate: loading the features of {args.db}") as waiting:
        from knotlog.analysis.evaluate.command import run_evaluate as run

        return run(args, waiting=waiting)


def _query_notes() -> str:
    from knotlog.analysis import catalog

    return catalog.listing()


COMMANDS: list[Command] = [
    Command(
        "index",
        "index episode files into a DuckDB database, incrementally",
        add_index_arguments,
        run_index,
        examples=(
            Example("knotlog index", f"index {DEFAULT_LOGDIR} into {DEFAULT_QUERY_DB}"),
            Example(
                "knotlog index logs/default --clouds --workers 2",
                "the same with each step's scene cloud, reading with two processes",
            ),
        ),
    ),
    Command(
        "query",
        "run read-only SQL on the index and print the result",
        add_query_arguments,
        run_query,
        examples=(
            Example('knotlog query "SHOW ALL TABLES"', "the index's tables and views"),
            Example('knotlog query "DESCRIBE steps"', "the columns of the steps table"),
            Example(
                'knotlog query "FROM failure_reasons" --format csv',
                "why each primitive failed, and how often, as CSV",
            ),
        ),
        notes=_query_notes,
    ),
    Command(
        "features",
        "compute every indexed step's features (TSC, VFH baseline, trajectory) into the index",
        add_features_arguments,
        run_features,
        examples=(
            Example("knotlog features --workers 2", "every feature set of every indexed step"),
            Example("knotlog features --kind tsc,vfh", "only the TSC and VFH features"),
        ),
    ),
    Command(
        "evaluate",
        "cross-validate SVMs on the features: the paper's Table 1, nested CV, controls, curves",
        add_evaluate_arguments,
        run_evaluate,
        examples=(
            Example(
                "knotlog evaluate --workers 2",
                f"every protocol on every feature set, into {DEFAULT_LOGDIR}/report/",
            ),
            Example(
                "knotlog evaluate --protocol paper --features tsc,vfh",
                "the paper's Table 1 only, for TSC and VFH",
            ),
            Example(
                "knotlog evaluate --protocol nested --repeats 1 --permutations 1 "
                f"--out {DEFAULT_LOGDIR}/quick-report",
                "a quicker nested estimate, in a report of its own",
            ),
        ),
    ),
]
