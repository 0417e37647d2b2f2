"""Machine-readable benchmark results: `bench/results/<name>.json`, each with the machine,
the versions and the date it was measured on, from which docs/performance.md is made
(`python -m bench.page`). A benchmark takes `--results DIR` (`add_option`), builds its
rows with `row`, `at_most` and `at_least` (a figure held to a target), and ends with
`report`."""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
from argparse import ArgumentParser, Namespace
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
REPO = RESULTS.parent.parent
Row = dict[str, Any]


def machine() -> dict[str, Any]:
    """CPU model, cores, load, and the numerical libraries (recorder's platform record)."""
    from knotlog.recorder.log.platform_info import platform_info

    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": model or platform.processor(),
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "system": f"{platform.system()} {platform.release()}",
        **platform_info(),
    }


def commit() -> str:
    try:
        done = subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        )
        return done.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write(name: str, rows: list[dict[str, Any]], *, command: str, folder: Path = RESULTS) -> Path:
    """Write `rows` (each {"quantity", "value", "unit", ...}) with their context to
    `folder/<name>.json` (a smoke run passes a scratch folder, so bench/results keeps the
    full-size figures)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    record = {
        "benchmark": name,
        "command": command,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": commit(),
        "machine": machine(),
        "rows": rows,
    }
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def row(quantity: str, value: float, unit: str, *, what: str | None = None) -> Row:
    """One figure: `{"quantity", "value", "unit"}`, with `what` it measures when given."""
    out: Row = {"quantity": quantity, "value": value, "unit": unit}
    if what is not None:
        out["what"] = what
    return out


def _limit(limit: float, unit: str) -> str:
    """A target's limit as the page shows it: `5%`, `2 s`, `1.1`."""
    if unit == "share":
        return f"{limit:.0%}"
    return f"{limit:g} {unit}" if unit not in ("ratio", "") else f"{limit:g}"


def at_most(
    quantity: str, value: float, limit: float, unit: str = "ratio", *, what: str | None = None
) -> Row:
    """A figure held to a target: `row` with `"target": "<= limit"` and whether it was met."""
    target = f"<= {_limit(limit, unit)}"
    return {**row(quantity, value, unit, what=what), "target": target, "met": value <= limit}


def at_least(
    quantity: str, value: float, limit: float, unit: str = "ratio", *, what: str | None = None
) -> Row:
    """`at_most`'s counterpart: `"target": ">= limit"` and whether it was met."""
    target = f">= {_limit(limit, unit)}"
    return {**row(quantity, value, unit, what=what), "target": target, "met": value >= limit}


def add_option(parser: ArgumentParser) -> None:
    """`--results DIR`: where `report` writes (a smoke run passes a scratch folder)."""
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS,
        metavar="DIR",
        help="write <name>.json there (default: bench/results)",
    )


def command(prog: str, args: Namespace) -> str:
    """The command line that measured: `prog` and every option that has a value, in the
    parser's order (defaults included, so the sizes are on record), paths inside the
    repository relative to it, and `--results` left out (it changes no figure)."""
    words = [prog]
    for dest, value in vars(args).items():
        if dest == "results" or value is None or value is False:
            continue
        words.append("--" + dest.replace("_", "-"))
        if isinstance(value, Path) and value.is_relative_to(REPO):
            words.append(str(value.relative_to(REPO)))
        elif value is not True:
            words.append(str(value))
    return " ".join(words)


def report(name: str, rows: list[Row], *, prog: str, args: Namespace) -> Path:
    """Write `rows` to `args.results/<name>.json` with the command line, and say where."""
    path = write(name, rows, command=command(prog, args), folder=args.results)
    print(f"results: {path}")
    return path
