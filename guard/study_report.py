"""`guard-study`'s report: `report.json` (every figure, machine-readable) and
`report.md` (the tables and the figure), from the rows of `study_results`."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from knotlog.analysis import feature_kinds
from knotlog.core.output_files import write_text
from knotlog.guard.study_results import Row
from knotlog.guard.study_stats import Interval
from knotlog.recorder.primitives import SEQUENCE

FIGURE = "guard-study.png"


def _finite(value: Any) -> Any:
    """JSON without NaN or infinity (null instead)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def write_json(path: Path, study: dict[str, Any], rows: Sequence[Row]) -> None:
    data = {"study": study, "rows": [r.as_dict() for r in rows]}
    write_text(path, json.dumps(_finite(data), indent=1, sort_keys=True) + "\n")


def _interval(i: Interval | None, digits: int = 3) -> str:
    if i is None or not math.isfinite(i.estimate):
        return "–"
    return f"{i.estimate:.{digits}f} [{i.low:.{digits}f}, {i.high:.{digits}f}]"


def _number(x: float | None, digits: int = 2) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def markdown(study: dict[str, Any], rows: Sequence[Row]) -> str:
    lines = [
        "# Guard study",
        "",
        f"{study['episodes']} episodes of base seed {study['base_seed']} "
        f"(noise {study['settings']['noise']:g}), the same episodes for every model and K. "
        "K = 1 is the unguarded robot (its episodes byte for byte), scored by each model; "
        "K > 1 draws K candidate plans per step before any runs and runs the one the "
        "model gives the highest probability of accomplishing the primitive. Intervals "
        "are 95 %: Wilson for knots per episode, the paired bootstrap over episodes "
        "against K = 1. How it is made: docs/guard.md.",
        "",
        "Models:",
        "",
    ]
    for m in study["models"]:
        lines.append(
            f"- {feature_kinds.title(m['kind'])} (`{m['kind']}`): `{m['path']}`, sha256 "
            f"{m['sha256'][:16]}, trained on {m['n_steps']} steps of base seeds "
            f"{', '.join(str(b) for b in m['base_seeds']) or 'unknown'}"
        )
    lines += [
        "",
        "## Knots",
        "",
        "| model | K | knots / episode | × K = 1 | steps / knot | give-ups | s / step "
        "| calibration error | p of the plan run | p of candidate 0 | another ran |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        error = r.reliability.calibration_error if r.reliability else None
        lines.append(
            f"| {feature_kinds.title(r.kind)} | {r.candidates} | "
            f"{_interval(r.knots_per_episode)} | {_interval(r.against_k1, 2)} | "
            f"{_number(r.steps_per_knot, 1)} | {r.give_ups} | {_number(r.s_per_step)} | "
            f"{_number(error)} | {_number(r.mean_probability)} | "
            f"{_number(r.mean_first_probability)} | {_number(r.chosen_other)} |"
        )
    lines += ["", f"![knots against K, and the reliability of the guard's pick]({FIGURE})", ""]
    lines += _failures(rows)
    lines += _picked(rows)
    lines += _scene(rows)
    return "\n".join(lines) + "\n"


def _failures(rows: Sequence[Row]) -> list[str]:
    names = [p.name for p in SEQUENCE]
    lines = [
        "## Failures per attempted primitive",
        "",
        "Failure rate (attempts) of each primitive.",
        "",
        "| model | K | " + " | ".join(names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for r in rows:
        cells = []
        for name in names:
            f = r.failures[name]
            rate = f["failure_rate"]
            cells.append(f"{_number(rate)} ({int(f['attempts'])})")
        lines.append(
            f"| {feature_kinds.title(r.kind)} | {r.candidates} | " + " | ".join(cells) + " |"
        )
    return [*lines, ""]


def _picked(rows: Sequence[Row]) -> list[str]:
    """What the guard moved the variation to, per primitive, against what the variation does
    to the primitive (from the unguarded steps)."""
    guarded = [r for r in rows if r.picked]
    if not guarded:
        return []
    lines = [
        "## What the guard picked",
        "",
        "Per primitive and part of the variation: its mean in the plans the guard ran, "
        "against the unguarded robot's (→), and in brackets what it does to the primitive: "
        "the unguarded success rate of steps above the part's median less that of those "
        "below. A guard that sees what a part does moves it the way of a positive bracket "
        "(up) or a negative one (down); offsets in millimetres.",
        "",
        "| model | K | primitive | grasp offset | target offset | height scale | speed scale |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in guarded:
        for primitive, parts in r.picked.items():
            cells = []
            for name, part in parts.items():
                scale = 1000.0 if name.endswith("_m") else 1.0
                digits = 1 if scale > 1 else 3
                cells.append(
                    f"{part['mean_unguarded'] * scale:.{digits}f} → "
                    f"{part['mean_ran'] * scale:.{digits}f} "
                    f"({part['success_above_median_less_below']:+.2f})"
                )
            title = feature_kinds.title(r.kind)
            lines.append(f"| {title} | {r.candidates} | {primitive} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _scene(rows: Sequence[Row]) -> list[str]:
    """Does the scene buy knots the trajectory alone does not? Each model's gain over its
    K = 1 at the largest K, beside the trajectory-only model's."""
    top = max((r.candidates for r in rows), default=1)
    best = [r for r in rows if r.candidates == top and r.difference_k1 is not None]
    if not best:
        return []
    lines = [
        "## Does the scene buy knots?",
        "",
        f"Knots per episode gained over K = 1 at K = {top} (paired, 95 %):",
        "",
    ]
    for r in best:
        lines.append(f"- {feature_kinds.title(r.kind)}: {_interval(r.difference_k1)}")
    return [*lines, ""]
