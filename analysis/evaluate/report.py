"""report.json and report.md from an `Evaluation`. Nothing in either depends on the time
or the machine, so the same seed and settings give the same files."""

from __future__ import annotations

import json
from dataclasses import asdict
from importlib.metadata import version
from pathlib import Path
from typing import Any

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate import plots
from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.settings import PAPER_TABLE_1
from knotlog.core import output_files

PACKAGES = ("knotlog", "scikit-learn", "numpy", "scipy")


def software() -> dict[str, str]:
    return {name: version(name) for name in PACKAGES}


def as_json(result: Evaluation) -> dict[str, Any]:
    return {
        "format": 1,
        "dataset": {
            "content_hash": result.dataset_hash,
            "n_steps": result.n_steps,
            "n_episodes": result.n_episodes,
            "class_counts": result.class_counts,
        },
        "features": result.feature_params,
        "settings": result.settings.as_json(),
        "solvers": result.solvers,
        "software": software(),
        "paper_protocol": [
            {
                "protocol": row.protocol,
                "C": row.C,
                "n_splits": row.n_splits,
                "test_size": row.test_size,
                "max_category": row.max_category,
                **row.errors,
            }
            for row in result.paper
        ],
        "nested": {name: asdict(r) for name, r in result.nested.items()},
        "paired_tests": [asdict(p) for p in result.paired],
        "permutation_control": {name: asdict(r) for name, r in result.permutation.items()},
        "learning_curve": [asdict(c) for c in result.learning],
        "semi_supervised": {
            "C": result.semi_C,
            "curves": [asdict(c) for c in result.semi_supervised],
        },
    }


def trial_name(protocol: str, C: float) -> str:
    return f"90-10% CV; C = {C:g}" if protocol == "90-10" else f"LOOCV; C = {C:g}"


def table_1(result: Evaluation, *, with_paper: bool) -> list[str]:
    """The Table 1 reproduction as Markdown lines: knotlog's errors in %, then the
    paper's for reference."""
    order: list[str] = [n for n in ("vfh", "tsc") if n in result.settings.feature_sets]
    order += [n for n in result.settings.feature_sets if n not in order]
    head = ["Trial", "Max Category", *(feature_kinds.title(n) for n in order)]
    if with_paper:
        head += ["paper: Max Category", "paper: VFH", "paper: TSC"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in result.paper:
        cells = [trial_name(row.protocol, row.C), _pct(row.max_category)]
        cells += [_pct(row.errors[n]) for n in order]
        if with_paper:
            cells += [f"{v:.1f}%" for v in PAPER_TABLE_1[(row.protocol, row.C)]]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f}%"


def write(result: Evaluation, out_dir: Path) -> tuple[Path, Path]:
    """report.json, report.md and its PNG figures in `out_dir`, each written to a
    temporary name and renamed, so a crash never leaves a half-written report."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = _figures(result, out_dir)
    json_path, md_path = out_dir / "report.json", out_dir / "report.md"
    output_files.write_text(json_path, json.dumps(as_json(result), indent=2) + "\n")
    output_files.write_text(md_path, "\n".join(markdown(result, figures)) + "\n")
    return md_path, json_path


def _figures(result: Evaluation, out_dir: Path) -> dict[str, str]:
    names: dict[str, str] = {}
    for name, nested in result.nested.items():
        names[f"confusion_{name}"] = f"confusion-{name}.png"
        plots.confusion(nested, out_dir / names[f"confusion_{name}"])
    majority = next(iter(result.nested.values())).max_category if result.nested else None
    if result.learning:
        names["learning"] = "learning-curve.png"
        plots.curves(
            result.learning,
            out_dir / names["learning"],
            xlabel="training steps",
            title="Learning curve (nested C search)",
            max_category=majority,
        )
    if result.semi_supervised:
        names["semi"] = "semi-supervised.png"
        plots.curves(
            result.semi_supervised,
            out_dir / names["semi"],
            xlabel="share of training steps labelled",
            title="Semi-supervised",
            max_category=majority,
        )
    return names


def markdown(result: Evaluation, figures: dict[str, str]) -> list[str]:
    from knotlog.analysis.evaluate.sections import body

    return body(result, figures, table_1(result, with_paper=True))
