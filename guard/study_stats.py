"""The statistics of `guard-study`: a rate with its Wilson interval, the paired bootstrap
of one run's knots against another's over the same episodes, and a reliability table."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
BOOTSTRAP_RESAMPLES = 4000
BOOTSTRAP_SEED = 0  # the resampling is part of the report: the same data, the same interval
RELIABILITY_BINS = 10


@dataclass(frozen=True)
class Interval:
    estimate: float
    low: float
    high: float

    def as_dict(self) -> dict[str, float]:
        return {"estimate": self.estimate, "low": self.low, "high": self.high}


def wilson(successes: int, n: int) -> Interval:
    """A proportion and its 95 % Wilson score interval (n = 0: NaN)."""
    if n == 0:
        return Interval(math.nan, math.nan, math.nan)
    p = successes / n
    z2 = Z95 * Z95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half))


def paired_ratio(treated: NDArray[np.floating], baseline: NDArray[np.floating]) -> Interval:
    """sum(treated) / sum(baseline) over the same episodes, with the 95 % percentile
    interval of the paired bootstrap (episodes resampled together); NaN when the
    baseline has no knot."""
    t, b = np.asarray(treated, np.float64), np.asarray(baseline, np.float64)
    if len(t) != len(b) or not len(t):
        raise ValueError(f"paired runs of {len(t)} and {len(b)} episodes")
    if b.sum() == 0:
        return Interval(math.nan, math.nan, math.nan)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    picks = rng.integers(0, len(t), size=(BOOTSTRAP_RESAMPLES, len(t)))
    tb, bb = t[picks].sum(axis=1), b[picks].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(bb > 0, tb / np.where(bb > 0, bb, 1.0), np.inf)
    low, high = np.quantile(ratios, [0.025, 0.975])
    return Interval(float(t.sum() / b.sum()), float(low), float(high))


def paired_difference(treated: NDArray[np.floating], baseline: NDArray[np.floating]) -> Interval:
    """mean(treated - baseline) over the same episodes, with the paired bootstrap's 95 %
    percentile interval."""
    d = np.asarray(treated, np.float64) - np.asarray(baseline, np.float64)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    picks = rng.integers(0, len(d), size=(BOOTSTRAP_RESAMPLES, len(d)))
    means = d[picks].mean(axis=1)
    low, high = np.quantile(means, [0.025, 0.975])
    return Interval(float(d.mean()), float(low), float(high))


@dataclass(frozen=True)
class ReliabilityBin:
    low: float
    high: float
    n: int
    mean_probability: float
    success_rate: float


@dataclass(frozen=True)
class Reliability:
    """Predicted probabilities of success against what happened, in equal-width bins."""

    bins: list[ReliabilityBin]
    n: int
    calibration_error: float  # expected calibration error: |rate - mean p|, weighted by n
    brier: float

    def as_dict(self) -> dict[str, object]:
        return {
            "n": self.n,
            "calibration_error": self.calibration_error,
            "brier": self.brier,
            "bins": [b.__dict__ for b in self.bins],
        }


def reliability(probability: NDArray[np.floating], success: NDArray[np.bool_]) -> Reliability:
    p = np.asarray(probability, np.float64)
    y = np.asarray(success, np.float64)
    edges = np.linspace(0.0, 1.0, RELIABILITY_BINS + 1)
    which = np.clip(np.searchsorted(edges, p, side="right") - 1, 0, RELIABILITY_BINS - 1)
    bins, error = [], 0.0
    for k in range(RELIABILITY_BINS):
        inside = which == k
        n = int(inside.sum())
        mean_p = float(p[inside].mean()) if n else math.nan
        rate = float(y[inside].mean()) if n else math.nan
        if n:
            error += n * abs(rate - mean_p)
        bins.append(ReliabilityBin(float(edges[k]), float(edges[k + 1]), n, mean_p, rate))
    n = len(p)
    return Reliability(
        bins,
        n,
        error / n if n else math.nan,
        float(np.mean((p - y) ** 2)) if n else math.nan,
    )
