"""report.json, report.md and report.html from an `Evaluation`. Nothing in them depends
on the time or the machine, so the same seed and settings give the same files (report.json
holds the command line as given; report.md and report.html leave out the options that
change no number)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from importlib.metadata import version
from pathlib import Path
from typing import Any

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate import failure_report, html_page, plots
from knotlog.analysis.evaluate.curves import Curve
from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.paper import trial_name
from knotlog.analysis.evaluate.provenance import Provenance, read_lock
from knotlog.analysis.evaluate.settings import PAPER_TABLE_1
from knotlog.analysis.evaluate.table import settings_hash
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
                "hard_margin": list(row.hard_margin),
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
        "failure_detection": failure_report.as_json(result),
    }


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


def write(
    result: Evaluation, out_dir: Path, *, command: tuple[str, ...] = ("knotlog", "evaluate")
) -> tuple[Path, Path]:
    """report.json, report.md, report.html and the PNG figures in `out_dir`, each written
    to a temporary name and renamed, so a crash never leaves a half-written report.
    `command`: the command line as given, the program named `knotlog`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figures: dict[str, str] = {}
    for draw in FIGURES:
        figures.update(draw(result, out_dir))
    origin = Provenance(
        version=software()["knotlog"],
        lock=read_lock(),
        command=command,
        dataset_hash=result.dataset_hash,
        settings_hash=settings_hash(result),
    )
    json_path, md_path = out_dir / "report.json", out_dir / "report.md"
    document = as_json(result)
    document["provenance"] = asdict(origin)
    output_files.write_text(json_path, json.dumps(document, indent=2) + "\n")
    lines = markdown(result, figures, provenance=origin)
    output_files.write_text(md_path, "\n".join(lines) + "\n")
    output_files.write_text(out_dir / "report.html", html_page.page(lines, out_dir))
    return md_path, json_path


def _confusions(result: Evaluation, out_dir: Path) -> dict[str, str]:
    names = {}
    for name, nested in result.nested.items():
        names[f"confusion_{name}"] = f"confusion-{name}.png"
        plots.confusion(nested, out_dir / names[f"confusion_{name}"])
    return names


def _majority(result: Evaluation) -> float | None:
    return next(iter(result.nested.values())).max_category if result.nested else None


def _learning(result: Evaluation, out_dir: Path) -> dict[str, str]:
    return _curves(
        result, result.learning, out_dir / "learning-curve.png", key="learning",
        xlabel="training steps", title="Learning curve (nested C search)",
    )  # fmt: skip


def _semi(result: Evaluation, out_dir: Path) -> dict[str, str]:
    return _curves(
        result, result.semi_supervised, out_dir / "semi-supervised.png", key="semi",
        xlabel="share of training steps labelled", title="Semi-supervised",
    )  # fmt: skip


def _curves(
    result: Evaluation, curves: list[Curve], path: Path, *, key: str, xlabel: str, title: str
) -> dict[str, str]:
    if not curves:
        return {}
    plots.curves(curves, path, xlabel=xlabel, title=title, max_category=_majority(result))
    return {key: path.name}


# Every figure of the report, in one list: each draws its PNG files into the report's
# folder and returns them by the key the sections refer to them by.
FIGURES: tuple[Callable[[Evaluation, Path], dict[str, str]], ...] = (
    _confusions,
    _learning,
    _semi,
    failure_report.figures,
)


def markdown(result: Evaluation, figures: dict[str, str], *, provenance: Provenance) -> list[str]:
    from knotlog.analysis.evaluate.sections import body

    return body(result, figures, table_1(result, with_paper=True), provenance=provenance)
