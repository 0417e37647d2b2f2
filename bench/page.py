"""Write docs/performance.md from bench/results/*.json: `python -m bench.page`.

One section per benchmark that has written results (`bench.results.write`): what was
measured, on which machine and versions, when, at which commit, and the figures. The page
is rewritten up to MANUAL_MARKER; what follows it (figures measured by hand, before a
benchmark wrote results, each with its command) is kept as it is."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from bench.results import RESULTS

PAGE = RESULTS.parent.parent / "docs" / "performance.md"
INTRO = """# Performance

Made by `python -m bench.page` from the machine-readable results the benchmarks write to
`bench/results/` (`just bench` runs them). Each benchmark measures its baseline in the
same run, so the ratios are the figures to compare across machines; absolute times depend
on the machine and its load, both recorded with each result.
"""
MANUAL_MARKER = "<!-- bench.page writes everything above this line; it keeps what follows. -->"


def _value(row: dict[str, Any]) -> str:
    value, unit = row["value"], row.get("unit", "")
    if unit == "share":
        return f"{value:.1%}"
    if unit == "ratio":
        return f"{value:.3g}×"
    if isinstance(value, float):
        return f"{value:,.3g} {unit}".strip() if value < 100 else f"{value:,.0f} {unit}".strip()
    return f"{value:,} {unit}".strip()


def section(record: dict[str, Any]) -> str:
    machine = record["machine"]
    blas = ", ".join(sorted({b["kernels"] for b in machine.get("blas", [])}))
    lines = [
        f"## {record['benchmark']}",
        "",
        f"`{record['command']}`, {record['date']}, commit `{record['commit']}`; "
        f"{machine['cpu']}, {machine['cores']} cores (load {machine['load_average_1min']:.1f}), "
        f"Python {machine['python']}, numpy {machine['numpy']} "
        f"(SIMD {', '.join(machine['simd']['dispatched']) or 'baseline only'}), "
        f"scipy {machine['scipy']}, pybullet {machine['pybullet']}, BLAS {blas}.",
        "",
        "| quantity | value | target |",
        "|---|---|---|",
    ]
    for row in record["rows"]:
        what = f" ({row['what']})" if "what" in row else ""
        target = row.get("target", "")
        if target:
            target += " (met)" if row.get("met") else " (missed)"
        lines.append(f"| {row['quantity']}{what} | {_value(row)} | {target} |")
    return "\n".join(lines) + "\n"


def page(records: list[dict[str, Any]], old: str) -> str:
    """The page's text: the generated sections, then `old`'s part from MANUAL_MARKER on."""
    generated = INTRO + "".join("\n" + section(r) for r in records)
    at = old.find(MANUAL_MARKER)
    return generated + ("\n" + old[at:] if at >= 0 else "")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.page", description=__doc__)
    parser.add_argument("--results", type=Path, default=RESULTS, metavar="DIR")
    parser.add_argument("--page", type=Path, default=PAGE, metavar="FILE")
    args = parser.parse_args(argv)
    records = [json.loads(p.read_text()) for p in sorted(args.results.glob("*.json"))]
    old = args.page.read_text() if args.page.is_file() else ""
    args.page.parent.mkdir(parents=True, exist_ok=True)
    args.page.write_text(page(records, old))
    print(f"wrote {args.page} ({len(records)} benchmarks)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
