"""How the evaluation's cost grows with the steps, for both solvers: the nested
cross-validation of TSC and VFH (outer stratified 5-fold x 4, a 5-fold grid search over 9
values of C inside each: the evaluation's own `nested.run_one`) at 300, 1,500 and 3,000
steps, with LIBSVM (the exact path: span coordinates, then Gram matrices) and with
LIBLINEAR (the scalable path: dual coordinate descent on CSR features); seconds per step,
and each path's growth exponent (the least-squares slope of log time on log steps).

The steps are synthetic, made like bench.evaluate's (sparse non-negative histograms around
class prototypes) but at the fill measured on the default dataset (TSC 1.05 % non-zero,
VFH and trajectory 24.6 %), in the default dataset's 7 classes and shares, and with 30 %
of the steps drawn from another class's prototype so that the classes overlap as the real
ones do (nested errors of about 30 %, where LIBSVM is slowest). `--db FILE` adds the same
rows on stratified subsets of a real featurised index (logs/study: 1,500 steps).

LIBLINEAR runs every outer fold (`--liblinear-folds`: fewer); LIBSVM, whose fits on 3,000
steps take minutes, runs `--libsvm-folds` of the 20 (the first repeat's), scaled to 20.
Targets: LIBLINEAR's exponent <= 1.2 from the smallest to the largest size, its nested
evaluation of TSC and VFH on the largest size under 5 minutes (wall time, with the load
average beside it).
`python -m bench.evaluate_scaling` writes bench/results/evaluate_scaling.json.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from sklearn.model_selection import StratifiedShuffleSplit

from bench import results
from bench.results import at_most, row
from knotlog.analysis.evaluate import nested
from knotlog.analysis.evaluate.fits import Runner, quiet
from knotlog.analysis.evaluate.prepared import Prepared, prepare
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn import dataset
from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.solvers import LIBLINEAR, LIBSVM
from knotlog.analysis.learn.span import span_coordinates

SIZES = (300, 1500, 3000)
LIBSVM_FOLDS = 5
MAX_EXPONENT = 1.2
MAX_NESTED_S = 300.0
CLASS_STEPS = (114, 46, 39, 12, 56, 10, 26)  # the default dataset's 7 classes
OVERLAP = 0.3  # steps drawn from another class's prototype
SETS = {  # name: (blocks, share of non-zero values, as measured on the default dataset)
    "tsc": ((Block("tsc_left", 0, 19_800), Block("tsc_right", 19_800, 39_600)), 0.0105),
    "vfh": ((Block("vfh", 0, 308), Block("traj", 308, 370)), 0.246),
}


class Bar:
    def advance(self, n: int = 1) -> None:
        pass


def synthetic(n: int, seed: int) -> tuple[dict[str, sparse.csr_matrix], NDArray[np.str_]]:
    """`n` steps of both feature sets as CSR matrices, and their labels."""
    rng = np.random.default_rng(seed)
    shares = np.array(CLASS_STEPS) / sum(CLASS_STEPS)
    codes = rng.choice(len(shares), size=n, p=shares)
    drawn = np.where(rng.random(n) < OVERLAP, rng.integers(0, len(shares), n), codes)
    out = {}
    for name, (blocks, fill) in SETS.items():
        width = blocks[-1].stop
        half = max(1, round(fill * width / 2))  # prototype bins, and noise bins, per step
        shared = rng.choice(width, size=half, replace=False)
        prototypes = []
        for _ in shares:  # half of each prototype's bins shared by all, half its own
            bins = shared.copy()
            own = rng.random(half) < 0.5
            bins[own] = rng.choice(width, size=int(own.sum()))
            prototypes.append((bins, rng.random(half)))
        rows = []
        for c in drawn:
            bins, heights = prototypes[c]
            keep = rng.random(half) < 0.7
            cols = np.concatenate([bins[keep], rng.choice(width, size=half)])
            values = np.concatenate([heights[keep] * rng.uniform(0.5, 1.5, keep.sum()),
                                     rng.random(half)])  # fmt: skip
            step = sparse.csr_matrix((values, (np.zeros(len(cols), int), cols)), (1, width))
            step.sum_duplicates()
            rows.append(step)
        out[name] = sparse.vstack(rows, format="csr")
    return out, np.array([f"c{c}" for c in codes])


def prepared(name: str, X: sparse.csr_matrix, solver: str) -> Prepared:
    blocks = SETS[name][0]
    if solver == LIBLINEAR:
        return Prepared(name, X, blocks, X.shape[1], solver)
    values, reduced = span_coordinates(X.toarray(), blocks)
    return Prepared(name, values, reduced, X.shape[1], solver)


def nested_seconds(
    sets: dict[str, sparse.csr_matrix] | dict[str, Prepared],
    y: NDArray[np.str_],
    solver: str,
    *,
    folds: int,
    workers: int,
) -> tuple[float, dict[str, float]]:
    """Wall seconds of the nested cross-validation of every set (preparing included),
    scaled to all outer folds when only the first `folds` run; and each set's error (of
    the folds run)."""
    settings = EvaluationSettings(workers=workers)
    with quiet():
        splits = nested.outer_splits(y, settings, settings.outer_repeats)
    timed = splits[:folds]
    started, errors = time.perf_counter(), {}
    for name, X in sets.items():
        data = X if isinstance(X, Prepared) else prepared(name, X, solver)
        with quiet():
            result = nested.run_one(data, y, timed, settings, Runner(Bar(), workers))
        errors[name] = result.error
    return (time.perf_counter() - started) * len(splits) / len(timed), errors


def exponent(sizes: list[int], seconds: list[float]) -> float:
    """The least-squares slope of log seconds on log steps."""
    return float(np.polyfit(np.log(sizes), np.log(seconds), 1)[0])


Make = Callable[[int, str], tuple[Any, NDArray[np.str_]]]  # (steps, solver) -> (sets, labels)


def _measure(
    label: str, sizes: list[int], make: Make, args: argparse.Namespace
) -> list[results.Row]:
    out: list[results.Row] = []
    for solver in (LIBLINEAR, LIBSVM):
        folds = args.liblinear_folds if solver == LIBLINEAR else args.libsvm_folds
        times = []
        for n in sizes:
            sets, y = make(n, solver)
            load = os.getloadavg()[0]
            seconds, errors = nested_seconds(sets, y, solver, folds=folds, workers=args.workers)
            times.append(seconds)
            how = "all 20 outer folds" if folds >= 20 else f"{folds} of 20 outer folds, scaled"
            errs = ", ".join(f"{k} {100 * v:.1f}%" for k, v in errors.items())
            print(f"| {label} | {solver} | {n:,} | {seconds:.1f} | {1e3 * seconds / n:.1f} "
                  f"| {load:.1f} | {how}; {errs} |", flush=True)  # fmt: skip
            out += [
                row(f"{label}, {solver}, {n} steps: nested TSC + VFH", seconds, "s",
                    what=f"{how}; load average {load:.1f} at the start; {errs}"),
                row(f"{label}, {solver}, {n} steps: per step", 1e3 * seconds / n, "ms"),
            ]  # fmt: skip
        slope = exponent(sizes, times)
        name = f"{label}, {solver}: growth exponent, {sizes[0]} to {sizes[-1]} steps"
        if solver == LIBLINEAR and label == "synthetic":
            out.append(at_most(name, slope, MAX_EXPONENT, "exponent"))
            out.append(at_most(f"{label}, liblinear, {sizes[-1]} steps: nested TSC + VFH, wall",
                               times[-1], MAX_NESTED_S, "s"))  # fmt: skip
        else:
            out.append(row(name, slope, "exponent"))
        print(f"\n{name}: {slope:.2f}\n", flush=True)
    return out


def real_subsets(db: Path, sizes: list[int]) -> Make:
    """Stratified subsets (seed 0) of the index's steps, of each of `sizes` (those above
    its size dropped), prepared for the solver."""
    data = dataset.load(db, tuple(SETS))

    def make(n: int, solver: str) -> tuple[dict[str, Prepared], NDArray[np.str_]]:
        rows = np.arange(data.n_steps)
        if n < data.n_steps:
            split = StratifiedShuffleSplit(1, train_size=n, random_state=0)
            rows = np.sort(next(split.split(rows, data.labels))[0])
        features = {k: replace(m, values=m.values[rows]) for k, m in data.features.items()}
        subset = replace(data, labels=data.labels[rows], features=features)
        return prepare(subset, tuple(SETS), solver), subset.labels

    sizes[:] = [n for n in sizes if n <= data.n_steps]
    return make


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.evaluate_scaling", description=__doc__)
    parser.add_argument("--sizes", default=",".join(map(str, SIZES)), metavar="N,N,...",
                        help="synthetic sizes, '' for none (default: 300,1500,3000)")  # fmt: skip
    parser.add_argument("--libsvm-folds", type=int, default=LIBSVM_FOLDS, metavar="K",
                        help="outer folds LIBSVM runs, of 20 (default: 5)")  # fmt: skip
    parser.add_argument("--liblinear-folds", type=int, default=20, metavar="K",
                        help="outer folds LIBLINEAR runs, of 20 (default: 20)")  # fmt: skip
    parser.add_argument("--workers", type=int, default=1, metavar="K",
                        help="processes fitting folds (default: 1)")  # fmt: skip
    parser.add_argument("--db", type=Path, metavar="FILE",
                        help="also on stratified subsets of this featurised index")  # fmt: skip
    parser.add_argument("--db-sizes", default="300,750,1500", metavar="N,N,...")
    results.add_option(parser)
    args = parser.parse_args(argv)
    sizes = [int(n) for n in args.sizes.split(",") if n]  # none: only --db's rows
    print("| data | solver | steps | seconds | ms / step | load | how |")
    print("|---|---|---:|---:|---:|---:|---|")
    cache: dict[int, tuple[dict[str, sparse.csr_matrix], NDArray[np.str_]]] = {}

    def made(n: int, solver: str) -> tuple[dict[str, sparse.csr_matrix], NDArray[np.str_]]:
        if n not in cache:
            cache[n] = synthetic(n, seed=0)
        return cache[n]

    rows = _measure("synthetic", sizes, made, args) if sizes else []
    if args.db is not None:
        db_sizes = [int(n) for n in args.db_sizes.split(",")]
        make = real_subsets(args.db, db_sizes)
        rows += _measure(f"real ({args.db})", db_sizes, make, args)
    results.report("evaluate_scaling", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
