"""Evaluation benchmarks: the paper's full protocol (Table 1: 20 90-10 splits for three
values of C, leave-one-out for two) for TSC and VFH, on the default dataset and on 3,000
synthetic steps of the same widths, and the exact fast path against plain LIBSVM.
Every protocol row times the evaluation's own fits (`make_gram_svm` on span coordinates).

`python -m bench.evaluate` (part of `just bench`). The default dataset is the one `just
demo` records and featurises (logs/default/index.duckdb); without it that part is skipped
with a note. The baseline, measured in the same run: the same SVM fits on the raw
features (`SVC(kernel="linear")` on 39,600 TSC values per step) instead of their span
coordinates (analysis.learn.span), which give the same decisions. The large dataset is
`just study`'s (logs/study) when it is there and `--synthetic` is not given, else 3,000
synthetic steps; its rows are timed on a sample of their splits and scaled to all.
`--db FILE` takes another featurised index for the default dataset's rows, and
`--large-steps N` another size of synthetic data (the smoke test's, tests/test_bench_smoke.py).
Writes bench/results/evaluate.json (`bench.results`; `--results DIR` writes there instead).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bench import results
from bench.results import at_most, row
from knotlog.analysis.evaluate import paper
from knotlog.analysis.evaluate.fits import Runner, cross_folds
from knotlog.analysis.evaluate.prepared import Prepared, prepare
from knotlog.analysis.evaluate.settings import PAPER_90_10_C, PAPER_LOOCV_C, EvaluationSettings
from knotlog.analysis.features.vfh import N_VFH
from knotlog.analysis.learn import dataset
from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.span import span_coordinates
from knotlog.analysis.learn.svm import make_gram_svm, make_svm

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DB = REPO / "logs" / "default" / "index.duckdb"
STUDY_DB = REPO / "logs" / "study" / "index.duckdb"
TARGET_S = 60.0
LARGE_STEPS = 3000
LOOCV_SAMPLE = 20  # leave-one-out folds timed per C on the large dataset
NINETY_TEN_SAMPLE = 5  # of the 20 90-10 splits, timed per C on the large dataset
BASELINE_SPLITS = 5  # raw-feature fits timed per comparison


class Bar:
    def advance(self, n: int = 1) -> None:
        pass


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _fits_s(
    data: Prepared, y: NDArray[np.str_], splits: list[Any], C: float, *, make: Any = make_gram_svm
) -> float:
    started = time.perf_counter()
    for _ in cross_folds(make(C, data.blocks), data.X, y, splits, run=Runner(Bar())):
        pass
    return time.perf_counter() - started


def bench_default(db: Path) -> list[results.Row]:
    if not db.is_file():
        print(f"{db} is missing: run `just demo` first; default-dataset rows skipped.\n")
        return []
    data = dataset.load(db, ("tsc", "vfh"))
    started = time.perf_counter()
    sets = prepare(data, ("tsc", "vfh"))
    prepare_s = time.perf_counter() - started
    started = time.perf_counter()
    rows = paper.run(sets, data.labels, EvaluationSettings(), Runner(Bar()))
    protocol_s = time.perf_counter() - started
    n_fits = paper.n_fits(data.n_steps, 2)
    # Baseline: the same 90-10 fits on the raw TSC features.
    raw = Prepared("tsc", data.features["tsc"].values, data.features["tsc"].blocks, 0)
    splits = paper.ninety_ten_splits(data.n_steps, 0)[:BASELINE_SPLITS]
    raw_s = _fits_s(raw, data.labels, splits, 0.01, make=make_svm)
    span_s = _fits_s(sets["tsc"], data.labels, splits, 0.01)
    print(f"Paper protocol, TSC and VFH, default dataset ({data.n_steps} steps, {n_fits} fits)\n")
    print(_row(["quantity", "seconds", "target"]))
    print(_row(["---", "---:", "---"]))
    print(_row(["span coordinates of both sets (once)", f"{prepare_s:.2f}", ""]))
    verdict = "met" if prepare_s + protocol_s <= TARGET_S else "missed"
    print(_row(["full protocol (5 rows x 2 sets)", f"{protocol_s:.1f}",
                f"<= {TARGET_S:.0f} s with prepare: {verdict}"]))  # fmt: skip
    print()
    print(f"One TSC fit + prediction (90-10, C = 0.01), mean of {BASELINE_SPLITS}\n")
    print(_row(["features", "ms / fit", "ratio to raw"]))
    print(_row(["---", "---:", "---:"]))
    raw_ms = f"{1e3 * raw_s / len(splits):.0f}"
    print(_row(["raw, 39,600 values, LIBSVM linear kernel (baseline)", raw_ms, "1.00"]))
    width = sets["tsc"].X.shape[1]
    per_fit_ms = 1e3 * span_s / len(splits)
    print(_row([f"span coordinates, {width} values, Gram to LIBSVM", f"{per_fit_ms:.0f}",
                f"{span_s / raw_s:.3f}"]))  # fmt: skip
    tsc = {r.protocol + f" C={r.C:g}": f"{100 * r.errors['tsc']:.1f}%" for r in rows}
    print(f"\n(TSC errors: {tsc})\n")
    fit = f"one TSC fit + prediction (90-10, C = 0.01), mean of {BASELINE_SPLITS}"
    return [
        row("default dataset: steps", data.n_steps, "steps"),
        row("default dataset: fits of the full protocol", n_fits, "fits"),
        row("span coordinates of both sets (once)", prepare_s, "s"),
        row("full protocol (5 rows x 2 sets)", protocol_s, "s"),
        at_most("full protocol with span coordinates", prepare_s + protocol_s, TARGET_S, "s"),
        row("fit on the raw features (baseline)", 1e3 * raw_s / len(splits), "ms",
            what=f"{fit}, 39,600 values, LIBSVM linear kernel"),
        row("fit on span coordinates", per_fit_ms, "ms",
            what=f"{fit}, {width} values, Gram to LIBSVM"),
        row("fit on span coordinates / on raw features", span_s / raw_s, "ratio"),
        *(row(f"TSC error, {r.protocol} C={r.C:g}", r.errors["tsc"], "share") for r in rows),
    ]  # fmt: skip


def _synthetic(n: int, seed: int) -> tuple[dict[str, Prepared], NDArray[np.str_]]:
    """TSC-wide and VFH-wide features of `n` steps in 7 classes: sparse non-negative
    histograms around class prototypes, like shape contexts."""
    rng = np.random.default_rng(seed)
    classes = np.array([f"c{i}" for i in range(7)])
    y = classes[rng.integers(0, 7, n)]
    sets = {}
    for name, width, blocks in (
        ("tsc", 39_600, (Block("tsc_left", 0, 19_800), Block("tsc_right", 19_800, 39_600))),
        ("vfh", N_VFH + 62, (Block("vfh", 0, N_VFH), Block("traj", N_VFH, N_VFH + 62))),
    ):
        prototypes = rng.random((7, width)) * (rng.random((7, width)) < 0.05)
        codes = np.searchsorted(classes, y)
        values = prototypes[codes] + 0.5 * rng.random((n, width)) * (rng.random((n, width)) < 0.03)
        X, reduced = span_coordinates(values, blocks)
        del values
        sets[name] = Prepared(name, X, reduced, width)
    return sets, y


def bench_large(*, synthetic: bool, n_synthetic: int) -> list[results.Row]:
    started = time.perf_counter()
    if STUDY_DB.is_file() and not synthetic:
        data = dataset.load(STUDY_DB, ("tsc", "vfh"))
        sets, y, what = prepare(data, ("tsc", "vfh")), data.labels, "steps of logs/study"
    else:
        sets, y = _synthetic(n_synthetic, 0)
        why = "--synthetic" if synthetic else "no logs/study: `just study` records real ones"
        what = f"synthetic steps ({why})"
    prepare_s = time.perf_counter() - started
    n = len(y)
    ninety_ten = paper.ninety_ten_splits(n, 0)
    loocv = paper.loocv_splits(n)
    n_loocv = min(LOOCV_SAMPLE, n)
    sample = [loocv[i] for i in np.linspace(0, n - 1, n_loocv).astype(int)]
    print(f"Paper protocol, TSC and VFH, {n:,} {what}\n")
    print(_row(["part", "fits", "seconds", "how"]))
    print(_row(["---", "---:", "---:", "---"]))
    print(_row(["load or synthesise + span coordinates", "", f"{prepare_s:.1f}", "measured"]))
    out = [
        row("large dataset: steps", n, "steps", what=what),
        row("large dataset: load or synthesise + span coordinates", prepare_s, "s"),
    ]
    total = prepare_s
    for C in PAPER_90_10_C:
        timed = ninety_ten[:NINETY_TEN_SAMPLE]
        seconds = sum(_fits_s(sets[k], y, timed, C) for k in sets) * len(ninety_ten) / len(timed)
        total += seconds
        print(_row([f"90-10, C = {C:g}", f"{2 * len(ninety_ten)}", f"{seconds:.0f}",
                    f"{2 * len(timed)} fits timed, scaled"]))  # fmt: skip
        how = f"{2 * len(ninety_ten)} fits, {2 * len(timed)} timed, scaled"
        out.append(row(f"large dataset: 90-10, C = {C:g}", seconds, "s", what=how))
    for C in PAPER_LOOCV_C:
        seconds = sum(_fits_s(sets[k], y, sample, C) for k in sets) * n / n_loocv
        total += seconds
        print(_row([f"LOOCV, C = {C:g}", f"{2 * n:,}", f"{seconds:.0f}",
                    f"{2 * n_loocv} folds timed, scaled"]))  # fmt: skip
        how = f"{2 * n:,} fits, {2 * n_loocv} timed, scaled"
        out.append(row(f"large dataset: LOOCV, C = {C:g}", seconds, "s", what=how))
    print(_row(["full protocol", "", f"{total:.0f}", f"{total / 60:.1f} min"]))
    print()
    out.append(row("large dataset: full protocol, estimated", total, "s"))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.evaluate", description=__doc__)
    parser.add_argument(
        "--db",
        type=Path,
        default=DEFAULT_DB,
        metavar="FILE",
        help="the default dataset's index (default: logs/default/index.duckdb)",
    )
    parser.add_argument("--skip-large", action="store_true", help="only the default dataset")
    parser.add_argument(
        "--synthetic",
        action="store_true",
        help="synthetic large dataset even when logs/study exists",
    )
    parser.add_argument(
        "--large-steps",
        type=int,
        default=LARGE_STEPS,
        metavar="N",
        help=f"synthetic steps (default: {LARGE_STEPS:,})",
    )
    results.add_option(parser)
    args = parser.parse_args(argv)
    if args.large_steps < 10:
        parser.error(
            f"--large-steps must be at least 10 (one 90-10 test step), got {args.large_steps}"
        )
    rows = bench_default(args.db)
    if not args.skip_large:
        rows += bench_large(synthetic=args.synthetic, n_synthetic=args.large_steps)
    results.report("evaluate", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
