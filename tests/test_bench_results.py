"""bench.results' helpers: a target row says whether it was met, and the recorded command
line holds every size but not where the results went."""

from __future__ import annotations

import argparse
from pathlib import Path

from bench import results


def parsed(argv: list[str]) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    parser = argparse.ArgumentParser(prog="python -m bench.example")
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--max-steps", type=int)
    parser.add_argument("--db", type=Path, default=results.REPO / "logs" / "x.duckdb")
    parser.add_argument("--synthetic", action="store_true")
    results.add_option(parser)
    return parser, parser.parse_args(argv)


def test_a_figure_within_its_target_is_met_and_one_beyond_it_is_not() -> None:
    assert results.at_most("ratio", 1.05, 1.10) == {
        "quantity": "ratio",
        "value": 1.05,
        "unit": "ratio",
        "target": "<= 1.1",
        "met": True,
    }
    assert results.at_most("time", 2.5, 2.0, "s")["met"] is False
    assert results.at_most("time", 2.5, 2.0, "s")["target"] == "<= 2 s"
    assert results.at_most("share", 0.04, 0.05, "share", what="w")["target"] == "<= 5%"
    assert results.at_most("difference", 0.0, 1e-3, "")["target"] == "<= 0.001"
    assert results.at_least("efficiency", 0.95, 0.9) == {
        "quantity": "efficiency",
        "value": 0.95,
        "unit": "ratio",
        "target": ">= 0.9",
        "met": True,
    }
    assert results.at_least("share", 0.5, 0.9, "share")["met"] is False


def test_the_command_line_holds_defaults_and_flags_but_not_the_results_folder(
    tmp_path: Path,
) -> None:
    parser, args = parsed(["--synthetic", "--results", str(tmp_path)])
    assert results.command(parser.prog, args) == (
        "python -m bench.example --steps 30 --db logs/x.duckdb --synthetic"
    )
    parser, args = parsed(["--max-steps", "2", "--db", str(tmp_path / "y.duckdb")])
    assert results.command(parser.prog, args) == (
        f"python -m bench.example --steps 30 --max-steps 2 --db {tmp_path / 'y.duckdb'}"
    )
    assert args.results == results.RESULTS


def test_report_writes_the_rows_where_results_points(tmp_path: Path) -> None:
    parser, args = parsed(["--results", str(tmp_path / "out")])
    rows = [results.row("steps", 3, "steps")]
    path = results.report("example", rows, prog=parser.prog, args=args)
    assert path == tmp_path / "out" / "example.json"
    assert '"command": "python -m bench.example --steps 30 --db logs/x.duckdb"' in path.read_text()
