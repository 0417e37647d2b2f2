"""LIBSVM's one-versus-one classifier in primal form, and Platt-calibrated confidences.

A linear C-SVC over k classes is k (k - 1) / 2 binary classifiers, one per pair (i, j),
i < j, in the order (0, 1), (0, 2), ..., (0, k-1), (1, 2), ... of the sorted classes. For
pair p the decision value is f_p(x) = w_p . x + b_p; LIBSVM's `svm_predict` gives a vote
to class i when f_p(x) > 0 and to class j otherwise (0 included), then predicts the class
with most votes, the first in class order on a tie. scikit-learn's `SVC.predict` is that
call. Here the weights w_p are stored in that orientation (scikit-learn flips the sign of
`coef_` and `intercept_` for two classes; `pairwise` undoes it).

Confidence (see `probabilities`): each pair's decision value becomes a probability with a
sigmoid fitted on out-of-fold decision values (Platt 2000, as LIBSVM's `sigmoid_train`
fits it, with Lin, Lin and Weng's targets and Newton steps), and the pairwise
probabilities are coupled into one distribution over the classes (Wu, Lin and Weng 2004,
LIBSVM's `multiclass_probability`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis.learn.matrices import Values, dense_rows

MIN_PROBABILITY = 1e-7  # LIBSVM clips pairwise probabilities to [1e-7, 1 - 1e-7]


def pairs(n_classes: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(n_classes) for j in range(i + 1, n_classes)]


def pairwise(svc: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The weights (n_pairs, n_features) and intercepts (n_pairs,) of a fitted linear
    `SVC`, in LIBSVM's orientation (positive: the pair's first class)."""
    classes = len(svc.classes_)
    dual = np.asarray(svc.dual_coef_, np.float64)  # (k - 1, n_SV)
    vectors = np.asarray(svc.support_vectors_, np.float64)
    starts = np.concatenate([[0], np.cumsum(svc.n_support_)]).astype(np.int64)
    coef = np.empty((len(pairs(classes)), vectors.shape[1]))
    for p, (i, j) in enumerate(pairs(classes)):
        si, sj = slice(starts[i], starts[i + 1]), slice(starts[j], starts[j + 1])
        coef[p] = dual[j - 1, si] @ vectors[si] + dual[i, sj] @ vectors[sj]
    intercept = np.asarray(svc.intercept_, np.float64).copy()
    if classes == 2:  # scikit-learn's public sign for two classes is LIBSVM's negated
        coef, intercept = -coef, -intercept
    return coef, intercept


def decisions(
    X: Values,
    coef: NDArray[np.float64],
    intercept: NDArray[np.float64],
    *,
    scale: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Decision values (n_samples, n_pairs) of the rows of `X` (an array or a CSR matrix,
    expanded a block of rows at a time), each first multiplied by `scale` when given.
    One sample at a time: a matrix product's rounding can depend on how many rows it is
    given, a sample's values must not."""
    out = np.empty((X.shape[0], len(coef)))
    n = 0
    for block in dense_rows(X):
        for x in block if scale is None else block * scale:
            out[n] = coef @ x + intercept
            n += 1
    return out


def votes(values: NDArray[np.float64], n_classes: int) -> NDArray[np.int64]:
    """Each class's one-vs-one votes (n_samples, n_classes), as `svm_predict` counts them."""
    counts = np.zeros((len(values), n_classes), np.int64)
    rows = np.arange(len(values))
    for p, (i, j) in enumerate(pairs(n_classes)):
        positive = values[:, p] > 0
        counts[rows, np.where(positive, i, j)] += 1
    return counts


def winners(values: NDArray[np.float64], n_classes: int) -> NDArray[np.int64]:
    """The voted class of each sample; a tie goes to the first class (`np.argmax`)."""
    out: NDArray[np.int64] = np.argmax(votes(values, n_classes), axis=1)
    return out


# -- Platt scaling and pairwise coupling ------------------------------------------------


def _objective(
    values: NDArray[np.float64], targets: NDArray[np.float64], a: float, b: float
) -> float:
    f = values * a + b
    # t f + log(1 + exp(-f)) for f >= 0, (t - 1) f + log(1 + exp(f)) otherwise
    linear = np.where(f >= 0, targets * f, (targets - 1) * f)
    return float(np.sum(linear + np.log1p(np.exp(-np.abs(f)))))


def sigmoid_train(values: NDArray[np.float64], positive: NDArray[np.bool_]) -> tuple[float, float]:
    """(A, B) of P(positive | f) = 1 / (1 + exp(A f + B)), LIBSVM's `sigmoid_train`."""
    prior1 = int(np.count_nonzero(positive))
    prior0 = len(values) - prior1
    max_iter, min_step, sigma, eps = 100, 1e-10, 1e-12, 1e-5
    hi, lo = (prior1 + 1.0) / (prior1 + 2.0), 1.0 / (prior0 + 2.0)
    targets = np.where(positive, hi, lo)
    a, b = 0.0, float(np.log((prior0 + 1.0) / (prior1 + 1.0)))
    fval = _objective(values, targets, a, b)
    for _ in range(max_iter):
        f = values * a + b
        e = np.exp(-np.abs(f))
        p = np.where(f >= 0, e / (1 + e), 1 / (1 + e))
        q = np.where(f >= 0, 1 / (1 + e), e / (1 + e))
        d2 = p * q
        h11 = sigma + float(np.sum(values * values * d2))
        h22 = sigma + float(np.sum(d2))
        h21 = float(np.sum(values * d2))
        d1 = targets - p
        g1, g2 = float(np.sum(values * d1)), float(np.sum(d1))
        if abs(g1) < eps and abs(g2) < eps:
            break
        det = h11 * h22 - h21 * h21
        da, db = -(h22 * g1 - h21 * g2) / det, -(-h21 * g1 + h11 * g2) / det
        gd = g1 * da + g2 * db
        step = 1.0
        while step >= min_step:
            new_a, new_b = a + step * da, b + step * db
            new_f = _objective(values, targets, new_a, new_b)
            if new_f < fval + 0.0001 * step * gd:
                a, b, fval = new_a, new_b, new_f
                break
            step /= 2.0
        if step < min_step:
            break  # the line search failed
    return a, b


def sigmoid(values: NDArray[np.float64], a: float, b: float) -> NDArray[np.float64]:
    f = values * a + b
    e = np.exp(-np.abs(f))
    out: NDArray[np.float64] = np.where(f >= 0, e / (1 + e), 1 / (1 + e))
    return out


def couple(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Class probabilities from pairwise ones, r[i, j] = P(i | i or j): LIBSVM's
    `multiclass_probability` (Wu, Lin and Weng 2004, method 2)."""
    k = len(r)
    if k == 2:
        return np.array([r[0, 1], r[1, 0]])
    Q = -r.T * r  # Q[t, j] = -r[j, t] r[t, j]
    np.fill_diagonal(Q, 0.0)
    np.fill_diagonal(Q, np.sum(np.square(r.T), axis=1) - np.square(np.diag(r)))
    p = np.full(k, 1.0 / k)
    eps, max_iter = 0.005 / k, max(100, k)
    for _ in range(max_iter):
        Qp = Q @ p
        pQp = float(p @ Qp)
        if float(np.max(np.abs(Qp - pQp))) < eps:
            break
        for t in range(k):
            diff = (-Qp[t] + pQp) / Q[t, t]
            p[t] += diff
            pQp = (pQp + diff * (diff * Q[t, t] + 2 * Qp[t])) / (1 + diff) / (1 + diff)
            Qp = (Qp + diff * Q[t]) / (1 + diff)
            p /= 1 + diff
    return p


def probabilities(values: NDArray[np.float64], platt: NDArray[np.float64]) -> NDArray[np.float64]:
    """Class probabilities (n_samples, n_classes) from decision values (n_samples,
    n_pairs) and each pair's sigmoid (n_pairs, 2)."""
    n_pairs = values.shape[1]
    k = round((1 + float(np.sqrt(1 + 8 * n_pairs))) / 2)
    out = np.empty((len(values), k))
    for n, row in enumerate(values):
        r = np.zeros((k, k))
        for p, (i, j) in enumerate(pairs(k)):
            a, b = platt[p]
            prob = float(sigmoid(row[p : p + 1], float(a), float(b))[0])
            r[i, j] = min(max(prob, MIN_PROBABILITY), 1 - MIN_PROBABILITY)
            r[j, i] = 1 - r[i, j]
        out[n] = couple(r)
    return out


def calibrate(
    values: NDArray[np.float64],
    y: NDArray[np.int64],
    known: NDArray[np.bool_],
    n_classes: int,
) -> NDArray[np.float64]:
    """Each pair's sigmoid (n_pairs, 2), fitted on the out-of-fold decision values
    `values` (n_samples, n_pairs) of the samples of the pair's two classes; `known`
    (n_samples, n_pairs) says which values exist (a fold whose training part lacked one
    of the two classes gave none)."""
    out = np.zeros((len(pairs(n_classes)), 2))
    for p, (i, j) in enumerate(pairs(n_classes)):
        mine = known[:, p] & ((y == i) | (y == j))
        out[p] = sigmoid_train(values[mine, p], y[mine] == i)
    return out


def pair_counts(y: NDArray[np.int64], known: NDArray[np.bool_], n_classes: int) -> list[int]:
    return [
        int(np.count_nonzero(known[:, p] & ((y == i) | (y == j))))
        for p, (i, j) in enumerate(pairs(n_classes))
    ]


def class_index(classes: Sequence[str], labels: Sequence[str]) -> NDArray[np.int64]:
    lookup = {c: n for n, c in enumerate(classes)}
    return np.array([lookup[str(label)] for label in labels], np.int64)
