"""The failure detection's figures, one function each: the ROC and the precision-recall
curve of "will fail" scored by p_failure, and the reliability diagram of the
confidences; one line per feature set in its colour (`plots.colour`), from the
out-of-fold predictions pooled over the outer repeats."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from sklearn.metrics import precision_recall_curve, roc_curve

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate.failure_detection import BINS, FeatureSetDetection
from knotlog.analysis.evaluate.out_of_fold import OutOfFold
from knotlog.analysis.evaluate.plots import colour, save_png
from knotlog.schemas.labels import LABEL_FAILURE as FAILURE


def _label(oof: OutOfFold, value: float | None, what: str) -> str:
    name = feature_kinds.title(oof.feature_set)
    return name if value is None else f"{name} ({what} {value:.2f})"


def roc(sets: Sequence[OutOfFold], detections: dict[str, FeatureSetDetection], path: Path) -> None:
    """The ROC curve of the failure class, per feature set, AUROC in the legend."""
    figure, axes = plt.subplots(figsize=(4.8, 4.4))
    for oof in sets:
        failed = oof.label == FAILURE
        if failed.all() or not failed.any():
            continue
        fpr, tpr, _ = roc_curve(failed, oof.p_failure)
        auroc = detections[oof.feature_set].all.auroc
        shade = colour(oof.feature_set)
        axes.plot(fpr, tpr, color=shade, label=_label(oof, auroc, "AUROC"))
    axes.plot([0, 1], [0, 1], color="grey", lw=1, ls=":", label="chance")
    axes.set_xlabel("false positive rate (non-failures flagged)")
    axes.set_ylabel("true positive rate (failures flagged)")
    axes.set_title("Failure detection: ROC (out-of-fold)")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="lower right")
    save_png(figure, path)


def precision_recall(
    sets: Sequence[OutOfFold], detections: dict[str, FeatureSetDetection], path: Path
) -> None:
    """The precision-recall curve of the failure class, per feature set, with the share
    of failures (a classifier's floor) and the precision bounds of the report."""
    figure, axes = plt.subplots(figsize=(4.8, 4.4))
    for oof in sets:
        failed = oof.label == FAILURE
        if not failed.any():
            continue
        precision, recall, _ = precision_recall_curve(failed, oof.p_failure)
        ap = detections[oof.feature_set].all.average_precision
        shade = colour(oof.feature_set)
        axes.step(recall, precision, where="post", color=shade, label=_label(oof, ap, "AP"))
    if sets:
        share = float(np.mean(sets[0].label == FAILURE))
        axes.axhline(share, color="grey", lw=1, ls=":", label="share of failures")
    for bound in (0.8, 0.9):
        axes.axhline(bound, color="black", lw=0.6, ls="--")
    axes.set_xlabel("recall of failure")
    axes.set_ylabel("precision of failure")
    axes.set_xlim(0, 1)
    axes.set_ylim(0, 1.02)
    axes.set_title("Failure detection: precision-recall (out-of-fold)")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="lower left")
    save_png(figure, path)


def reliability(sets: Sequence[OutOfFold], path: Path) -> None:
    """Accuracy against mean confidence in each of the `BINS` equal-width bins of the
    confidence in the predicted label, per feature set; the diagonal is calibrated."""
    figure, axes = plt.subplots(figsize=(4.8, 4.4))
    for oof in sets:
        bins = np.minimum(np.floor(oof.confidence * BINS), BINS - 1)
        used = np.unique(bins)
        mean = [float(np.mean(oof.confidence[bins == b])) for b in used]
        accuracy = [float(np.mean(oof.right[bins == b])) for b in used]
        shade = colour(oof.feature_set)
        axes.plot(
            mean, accuracy, marker="o", color=shade, label=feature_kinds.title(oof.feature_set)
        )
    axes.plot([0, 1], [0, 1], color="grey", lw=1, ls=":", label="calibrated")
    axes.set_xlabel("confidence in the predicted label (bin mean)")
    axes.set_ylabel("share of the bin's predictions right")
    axes.set_xlim(0, 1)
    axes.set_ylim(0, 1)
    axes.set_title(f"Reliability ({BINS} equal-width bins, out-of-fold)")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="upper left")
    save_png(figure, path)
