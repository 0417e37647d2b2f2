"""The report's figures, as PNG files (matplotlib, no display needed). `colour` is the
one colour of each feature set, in every figure."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: files only, never a window
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate.curves import Curve
from knotlog.analysis.evaluate.nested import NestedResult
from knotlog.core import output_files

PNG_METADATA = {"Software": None}  # no version stamp: same numbers give the same bytes
DPI = 110
# One colour per feature set, by its place among the kinds (matplotlib's tab10 cycle),
# so a set has the same colour in every figure of every report.
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
# A method by its line and marker (the colour is the feature set's).
METHOD_STYLES = {"supervised": "-o", "self_training": "--s", "label_spreading": ":^"}


def colour(feature_set: str) -> str:
    """The colour feature set `feature_set` has in every figure."""
    kinds = feature_kinds.names()
    place = kinds.index(feature_set) if feature_set in kinds else len(kinds)
    return PALETTE[place % len(PALETTE)]


def save_png(figure: Figure, path: Path) -> None:
    """`figure` laid out, written to `path` as a PNG of reproducible bytes, then closed."""
    figure.tight_layout()
    try:
        with output_files.writing(path) as temporary:
            figure.savefig(temporary, format="png", dpi=DPI, metadata=PNG_METADATA)
    finally:
        plt.close(figure)


def confusion(result: NestedResult, path: Path) -> None:
    counts = np.asarray(result.confusion, dtype=np.float64)
    shares = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1.0)
    n = len(result.classes)
    figure, axes = plt.subplots(figsize=(1.0 + 0.8 * n, 0.8 + 0.7 * n))
    axes.imshow(shares, cmap="Blues", vmin=0.0, vmax=1.0)
    for i in range(n):
        for j in range(n):
            ink = "white" if shares[i, j] > 0.6 else "black"
            axes.text(j, i, f"{int(counts[i, j])}", ha="center", va="center", color=ink)
    axes.set_xticks(range(n), result.classes, rotation=45, ha="right")
    axes.set_yticks(range(n), result.classes)
    axes.set_xlabel("predicted")
    axes.set_ylabel("true label")
    axes.set_title(
        f"{feature_kinds.title(result.feature_set)} (nested CV)", color=colour(result.feature_set)
    )
    save_png(figure, path)


def curves(
    lines: list[Curve], path: Path, *, xlabel: str, title: str, max_category: float | None
) -> None:
    figure, axes = plt.subplots(figsize=(6.4, 4.2))
    for curve in lines:
        name = feature_kinds.title(curve.feature_set)
        label = name if curve.method == "supervised" else f"{name}, {curve.method}"
        error = 100 * np.asarray(curve.error)
        spread = 100 * np.asarray(curve.std)
        tint = colour(curve.feature_set)
        axes.plot(curve.x, error, METHOD_STYLES[curve.method], label=label, color=tint)
        axes.fill_between(curve.x, error - spread, error + spread, alpha=0.12, color=tint)
    if max_category is not None:
        axes.axhline(100 * max_category, color="grey", lw=1, label="max category")
    axes.set_xlabel(xlabel)
    axes.set_ylabel("test error (%)")
    axes.set_title(title)
    axes.set_ylim(bottom=0)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7)
    save_png(figure, path)
