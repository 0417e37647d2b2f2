"""Write docs/performance.md from bench/results/*.json: `python -m bench.page`.

One section per benchmark that has written results (`bench.results.write`): what was
measured, on which machine and versions, when, at which commit, and the figures."""

from __future__ import annotations

import json
from typing import Any

from bench.results import RESULTS

PAGE = RESULTS.parent.parent / "docs" / "performance.md"
INTRO = """# Performance

Made by `python -m bench.page` from the machine-readable results the benchmarks write to
`bench/results/` (`just bench` runs them). Each benchmark measures its baseline in the
same run, so the ratios are the figures to compare across machines; absolute times depend
on the machine and its load, both recorded with each result.
"""


def _value(row: dict[str, Any]) -> str:
    value, unit = row["value"], row.get("unit", "")
    if unit == "share":
        return f"{value:.1%}"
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


def main() -> int:
    records = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    PAGE.parent.mkdir(exist_ok=True)
    PAGE.write_text(INTRO + "".join("\n" + section(r) for r in records))
    print(f"wrote {PAGE} ({len(records)} benchmarks)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
