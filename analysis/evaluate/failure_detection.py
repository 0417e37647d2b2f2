"""How well the out-of-fold predictions flag failures before they happen, from the rows
`knotlog evaluate` stores (`knotlog.analysis.evaluate.out_of_fold`): per feature set and
per attempted primitive, and over all of them, pooled over the outer repeats (each step
counts once per repeat).

- recall of `failure` at precision >= 0.8 and >= 0.9: over every threshold t on p_failure
  (a step flagged when p_failure >= t), the largest recall among those whose precision
  reaches the bound; 0 when none does;
- AUROC and average precision of "will fail" scored by p_failure (scikit-learn's
  `roc_auc_score` and `average_precision_score`; AUROC here as the Mann-Whitney
  statistic, its equal, from counts); None where a group lacks failures or non-failures;
- expected calibration error of the confidence: the predictions put into 10 equal-width
  bins of confidence ([0, 0.1), ..., [0.9, 1]), the mean over all predictions of
  |correct in the bin - confidence summed over the bin| / predictions.

The index view `failure_detection` (`knotlog.analysis.index.views`) computes the same
numbers from the `oof_predictions` table, summing floats in the same order, so they are
equal to the last bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.evaluate.out_of_fold import OutOfFold
from knotlog.schemas.labels import LABEL_FAILURE as FAILURE

PRECISIONS = (0.8, 0.9)
BINS = 10


@dataclass(frozen=True)
class Detection:
    """The failure detection of one feature set over one group of steps."""

    repeats: int
    n_steps: int  # distinct steps; every rate below pools repeats x steps predictions
    n_failures: int  # distinct failed steps
    recall_at_precision_80: float
    recall_at_precision_90: float
    auroc: float | None
    average_precision: float | None
    calibration_error: float


@dataclass(frozen=True)
class FeatureSetDetection:
    feature_set: str
    all: Detection
    by_attempted: dict[str, Detection]


def _thresholds(
    failed: NDArray[np.bool_], score: NDArray[np.float64]
) -> tuple[list[int], list[int]]:
    """Failures and others at each distinct score, highest first."""
    values, inverse = np.unique(score, return_inverse=True)
    pos = np.bincount(inverse, weights=failed, minlength=len(values)).astype(np.int64)
    neg = np.bincount(inverse, minlength=len(values)).astype(np.int64) - pos
    return pos[::-1].tolist(), neg[::-1].tolist()


def _calibration_error(oof: OutOfFold, rows: NDArray[np.intp]) -> float:
    confidence = oof.confidence[rows]
    bins = np.minimum(np.floor(confidence * BINS), BINS - 1)
    correct = oof.right[rows]
    gaps = 0.0
    for b in np.unique(bins):  # in bin order; rows already by repeat, episode, step
        mine = bins == b
        total = 0.0
        for c in confidence[mine].tolist():
            total += c
        gaps += abs(int(np.count_nonzero(correct[mine])) - total)
    return gaps / len(rows)


def detection(oof: OutOfFold, rows: NDArray[np.intp]) -> Detection:
    """The figures of the predictions at positions `rows` of `oof`."""
    failed = oof.label[rows] == FAILURE
    pos, neg = _thresholds(failed, oof.p_failure[rows])
    positives, negatives = sum(pos), sum(neg)
    best = dict.fromkeys(PRECISIONS, 0)
    twice_auc, precision_sum, tp, fp = 0, 0.0, 0, 0
    for p, n in zip(pos, neg, strict=True):
        twice_auc += n * (2 * tp + p)  # positives above, and half of those tied
        tp, fp = tp + p, fp + n
        precision_sum += p * tp / (tp + fp)
        for bound in PRECISIONS:
            if tp / (tp + fp) >= bound:
                best[bound] = max(best[bound], tp)
    keys = np.stack([oof.episode_id[rows], oof.step[rows].astype(np.int64)], axis=1)
    steps = np.unique(keys, axis=0)
    return Detection(
        repeats=len(np.unique(oof.repeat[rows])),
        n_steps=len(steps),
        n_failures=len(np.unique(keys[failed], axis=0)),
        recall_at_precision_80=best[0.8] / positives if positives else 0.0,
        recall_at_precision_90=best[0.9] / positives if positives else 0.0,
        auroc=twice_auc / (2 * positives * negatives) if positives and negatives else None,
        average_precision=precision_sum / positives if positives else None,
        calibration_error=_calibration_error(oof, rows),
    )


def detect(oof: OutOfFold) -> FeatureSetDetection:
    """The feature set's failure detection over all steps and per attempted primitive."""
    everything = np.arange(len(oof.repeat))
    return FeatureSetDetection(
        feature_set=oof.feature_set,
        all=detection(oof, everything),
        by_attempted={
            str(name): detection(oof, np.flatnonzero(oof.attempted == name))
            for name in np.unique(oof.attempted)
        },
    )
