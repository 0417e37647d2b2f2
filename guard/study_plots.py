"""The figure of `guard-study`: knots per episode against K for each model, with 95 %
intervals, beside the reliability diagram of each model's guard at the largest K (did
the plans it ran succeed as often as it said they would?)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate.plots import colour, save_png
from knotlog.guard.study_results import Row


def figure(rows: Sequence[Row], path: Path) -> None:
    fig, (knots, calibration) = plt.subplots(1, 2, figsize=(9.6, 4.2))
    kinds = list(dict.fromkeys(r.kind for r in rows))
    for place, kind in enumerate(kinds):
        mine = sorted((r for r in rows if r.kind == kind), key=lambda r: r.candidates)
        # Each model's points a little apart, so that equal K = 1 intervals do not hide.
        dodge = 1.0 + 0.04 * (place - (len(kinds) - 1) / 2)
        k = np.asarray([r.candidates for r in mine], np.float64) * dodge
        y = np.asarray([r.knots_per_episode.estimate for r in mine])
        # The interval always holds the estimate; clipped against rounding below zero.
        low = np.clip(y - np.asarray([r.knots_per_episode.low for r in mine]), 0.0, None)
        high = np.clip(np.asarray([r.knots_per_episode.high for r in mine]) - y, 0.0, None)
        shade = colour(kind)
        knots.errorbar(
            k,
            y,
            yerr=[low, high],
            color=shade,
            marker="o",
            capsize=3,
            label=feature_kinds.title(kind),
        )
        top = mine[-1]
        if top.reliability is not None:
            bins = [b for b in top.reliability.bins if b.n]
            calibration.plot(
                [b.mean_probability for b in bins],
                [b.success_rate for b in bins],
                color=shade,
                marker="o",
                label=f"{feature_kinds.title(kind)}, K={top.candidates} "
                f"(error {top.reliability.calibration_error:.2f})",
            )
    knots.set_xscale("log", base=2)
    ticks = sorted({r.candidates for r in rows})
    knots.set_xticks(ticks, [str(t) for t in ticks])
    knots.set_xlabel("candidates per step, K (1: the unguarded robot)")
    knots.set_ylabel("knots tied per episode (95 % interval)")
    knots.set_title("Knots against candidates")
    knots.grid(alpha=0.3)
    knots.legend(fontsize=7)
    calibration.plot([0, 1], [0, 1], color="grey", lw=1, ls=":", label="calibrated")
    calibration.set_xlim(0, 1)
    calibration.set_ylim(0, 1)
    calibration.set_xlabel("guard's probability the plan that ran succeeds")
    calibration.set_ylabel("share that succeeded")
    calibration.set_title("Reliability of the guard's pick")
    calibration.grid(alpha=0.3)
    calibration.legend(fontsize=7, loc="upper left")
    save_png(fig, path)
