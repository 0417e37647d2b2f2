"""The report's failure detection (`knotlog.analysis.evaluate.failure_detection`): its
report.json section, its figures and its report.md section, one function each, so that
the report's layout can place them."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from knotlog.analysis.evaluate import failure_plots
from knotlog.analysis.evaluate.captions import Captions
from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.failure_detection import BINS, PRECISIONS, Detection
from knotlog.analysis.feature_kinds import title

FIGURES = {
    "failure_roc": "failure-roc.png",
    "failure_precision_recall": "failure-precision-recall.png",
    "reliability": "reliability.png",
}


def _repeats(result: Evaluation) -> int:
    return next(iter(result.failure_detection.values())).all.repeats


def as_json(result: Evaluation) -> dict[str, Any]:
    """report.json's `failure_detection` section (empty without the nested protocol)."""
    if not result.failure_detection:
        return {}
    return {
        "pooled": f"over the {_repeats(result)} outer repeats: each step counts once per repeat",
        "precision_bounds": list(PRECISIONS),
        "calibration_bins": BINS,
        "feature_sets": {
            name: {
                "all": asdict(d.all),
                "by_attempted": {k: asdict(v) for k, v in d.by_attempted.items()},
            }
            for name, d in result.failure_detection.items()
        },
    }


def figures(result: Evaluation, out_dir: Path) -> dict[str, str]:
    """The failure detection's PNG files in `out_dir`; their names by key."""
    if not result.out_of_fold:
        return {}
    sets = list(result.out_of_fold.values())
    failure_plots.roc(sets, result.failure_detection, out_dir / FIGURES["failure_roc"])
    failure_plots.precision_recall(
        sets, result.failure_detection, out_dir / FIGURES["failure_precision_recall"]
    )
    failure_plots.reliability(sets, out_dir / FIGURES["reliability"])
    return dict(FIGURES)


def _value(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def _row(name: str, primitive: str, d: Detection) -> str:
    return (
        f"| {title(name)} | {primitive} | {d.n_failures} of {d.n_steps} "
        f"| {d.recall_at_precision_80:.2f} | {d.recall_at_precision_90:.2f} "
        f"| {_value(d.auroc)} | {_value(d.average_precision)} | {d.calibration_error:.3f} |"
    )


def section(result: Evaluation, figures: dict[str, str], captions: Captions) -> list[str]:
    """report.md's failure detection section, as lines, its table and figures numbered
    by `captions`."""
    if not result.failure_detection:
        return []
    lines = [
        "## Failure detection (nested cross-validation, out-of-fold)",
        "",
        "Does the classifier flag a step's failure before it is executed? Each step's "
        "probability of failure (p_failure, Platt-calibrated inside its outer training "
        f"part) from the nested cross-validation, pooled over the {_repeats(result)} outer "
        "repeats (each step counts once per repeat). Recall at precision 0.8 / 0.9: the "
        "share of failures flagged at the best threshold on p_failure whose flags are at "
        "least 80 % / 90 % failures (0: no threshold reaches it). AUROC and average "
        'precision of "will fail" (-: no failures, or only failures, to rank). '
        f"Calibration error: of the confidence in the predicted label, {BINS} equal-width "
        "bins (docs/evaluation.md). The index's `oof_predictions` table holds the "
        "predictions and its `failure_detection` view these figures.",
        "",
        *captions.table(
            "Failure detection per feature set and attempted primitive, pooled over the "
            "repeats; failures of steps counts each step once per repeat."
        ),
        "| feature set | attempted | failures of steps | recall at precision 0.8 "
        "| recall at precision 0.9 | AUROC | average precision | calibration error |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, d in result.failure_detection.items():
        lines += [_row(name, p, v) for p, v in d.by_attempted.items()]
        lines.append(_row(name, "all", d.all))
    lines.append("")
    for key, caption in (
        (
            "failure_roc",
            "ROC of the failure class per feature set: the out-of-fold p_failure "
            "of every step against its label, pooled over the repeats.",
        ),
        (
            "failure_precision_recall",
            "Precision against recall of the failure class per "
            "feature set, from the same p_failure.",
        ),
        (
            "reliability",
            "Reliability of the confidences: the share of right predictions "
            f"per bin of confidence ({BINS} equal-width bins), per feature set; the diagonal "
            "is a calibrated classifier.",
        ),
    ):
        lines += captions.figure(figures[key], caption)
    return lines
