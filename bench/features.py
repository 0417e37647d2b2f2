"""Feature benchmarks: TSC time per step at the defaults, VFH against PCL's tool, and
`knotlog features` throughput.

`python -m bench.features` (part of `just bench`). Synthetic steps (analysis.features.
synthetic): a ~1,000-point rope cloud, a 1.5 s trajectory at 60 Hz per gripper. The VFH
comparison runs `vfh` and `pcl_vfh_estimation` on the same 50,000-point cloud in this run;
PCL's figure is its whole process (start, read the ASCII PCD, compute, write), which is
what replacing it saves, with the compute time the tool itself reports alongside.
`knotlog features` runs on real recordings: 3 episodes of at most 3 steps recorded into a
temporary folder, copied to 12 files (36 steps at most), indexed with and without
`--clouds`; each case is a fresh index's features computed by one `knotlog features`
process, timed whole (start-up and imports included) and as the command reports it
(loading, computing and writing), then a second run that finds nothing to compute.
Writes bench/results/features.json (`bench.results`; `--results DIR` writes there
instead). `--steps`, `--repeats`, `--points`, `--source`, `--files` and `--cases` shrink
it for the smoke test (tests/test_bench_smoke.py).
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bench import results
from bench.results import at_most, row
from knotlog.analysis.features import (
    TrajectoryOnly,
    TrajectoryShapeContext,
    VFHBaseline,
    estimate_normals,
    vfh,
)
from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.pcl import pcl_vfh, vfh_tool
from knotlog.analysis.features.synthetic import rope_cloud, synthetic_step

REPO = Path(__file__).resolve().parents[1]
TSC_TARGET_MS = 10.0
COMMAND_FILES = 12
N_STEPS = 40
REPEATS = 5
VFH_POINTS = 50_000
VFH_ATOL = 1e-3  # our bins against PCL's (float32 sums in another order)


def _median_s(run: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def per_step_ms(estimator: StepFeatures, n_steps: int, repeats: int, n_points: int = 1000) -> float:
    steps = [synthetic_step(seed, seed % 3, n_points) for seed in range(n_steps)]
    estimator.fit(steps)
    estimator.transform(steps[:2])  # warm up (imports, caches)
    return 1e3 * _median_s(lambda: estimator.transform(steps), repeats) / n_steps


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def bench_steps(n_steps: int, repeats: int) -> list[results.Row]:
    print(
        "Features per step (1,000-point cloud, both grippers, "
        f"median of {repeats} runs of {n_steps} steps)\n"
    )
    print(_row(["feature set", "output size", "ms / step", "target"]))
    print(_row(["---", "---:", "---:", "---"]))
    cases: list[tuple[str, StepFeatures, str]] = [
        ("TSC, defaults (T=10, 15x11x12)", TrajectoryShapeContext(), f"<= {TSC_TARGET_MS:g} ms"),
        ("TSC, pooling='max' (every pose)", TrajectoryShapeContext(pooling="max"), ""),
        ("TSC, pooling='mean' (every pose)", TrajectoryShapeContext(pooling="mean"), ""),
        ("VFH baseline (normals + VFH + trajectory)", VFHBaseline(), ""),
        ("trajectory only", TrajectoryOnly(), ""),
    ]
    rows: list[results.Row] = []
    for name, estimator, target in cases:
        ms = per_step_ms(estimator, n_steps, repeats)
        verdict = f"{target} ({'met' if ms <= TSC_TARGET_MS else 'MISSED'})" if target else ""
        print(_row([name, f"{estimator.n_features_out_:,}", f"{ms:.2f}", verdict]))
        what = f"{estimator.n_features_out_:,} values, median of {repeats} runs of {n_steps} steps"
        quantity = f"features per step: {name}"
        rows.append(
            at_most(quantity, ms, TSC_TARGET_MS, "ms/step", what=what)
            if target
            else row(quantity, ms, "ms/step", what=what)
        )
    print()
    return rows


def bench_vfh(n_points: int, repeats: int) -> list[results.Row]:
    cloud = rope_cloud(np.random.default_rng(0), n_points)
    camera = np.zeros(3)  # PCL's tool always uses the viewpoint (0, 0, 0)
    normals = estimate_normals(cloud, 0.012, camera).astype(np.float32)
    ours_s = _median_s(lambda: vfh(cloud, normals, camera), repeats)
    print(f"VFH on the same {n_points:,}-point cloud (median of {repeats})\n")
    print(_row(["implementation", "ms", "PCL process / this"]))
    print(_row(["---", "---:", "---:"]))
    what = f"{n_points:,} points, median of {repeats}"
    rows = [row("vfh (numpy, in process)", 1e3 * ours_s, "ms", what=what)]
    if vfh_tool() is None:
        print(_row(["knotlog.analysis.features.vfh (numpy)", f"{1e3 * ours_s:.1f}", "-"]))
        print("\npcl_vfh_estimation is not installed (Debian pcl-tools): no comparison.")
        return rows
    runs = [pcl_vfh(cloud, normals) for _ in range(repeats)]
    pcl_s = statistics.median(run.wall_s for run in runs)
    difference = float(np.max(np.abs(runs[0].values - vfh(cloud, normals, camera))))
    equal = difference <= VFH_ATOL
    rows += [
        row("pcl_vfh_estimation, whole process", 1e3 * pcl_s, "ms", what=what),
        at_most("vfh / PCL's whole process", ours_s / pcl_s, 1.0, what="not slower than PCL"),
        at_most("largest bin difference from PCL's", difference, VFH_ATOL, ""),
    ]
    print(
        _row(["knotlog.analysis.features.vfh (numpy, in process)", f"{1e3 * ours_s:.1f}", "1.00"])
    )
    print(_row(["pcl_vfh_estimation, whole process", f"{1e3 * pcl_s:.1f}",
                f"{pcl_s / ours_s:.2f}"]))  # fmt: skip
    computes = [run.compute_ms for run in runs if run.compute_ms is not None]
    if computes:
        compute_ms = statistics.median(computes)
        print(_row(["  of which PCL's compute (its own report)", f"{compute_ms:.1f}",
                    f"{compute_ms / (1e3 * ours_s):.2f}"]))  # fmt: skip
        rows.append(row("PCL's compute (its own report)", compute_ms, "ms"))
    print(f"\nbins equal to PCL's (atol 1e-3): {equal}; target: not slower than PCL's process: "
          f"{'met' if ours_s <= pcl_s else 'MISSED'}")  # fmt: skip
    return rows


def _knotlog(*args: str) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "knotlog", *args, "--progress", "never"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    return done.stdout


def _indexed(sources: list[Path], folder: Path, clouds: bool, n_files: int) -> Path:
    folder.mkdir(parents=True)
    for i in range(n_files):
        shutil.copyfile(sources[i % len(sources)], folder / f"episode-{i}.mcap")
    _knotlog("index", str(folder), *(["--clouds"] if clouds else []))
    return folder / "index.duckdb"


def bench_command(source: Path | None, n_files: int, n_cases: int | None) -> list[results.Row]:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if source is None:
            source = root / "src"
            _knotlog("record", "--out", str(source), "--episodes", "3", "--max-steps", "3")
        sources = sorted(source.glob("episode-*.mcap"))
        cases = [
            ("tsc", 1, False),
            ("vfh", 1, False),
            ("traj", 1, False),
            ("tsc,vfh,traj", 1, False),
            ("tsc,vfh,traj", 2, False),
            ("tsc,vfh,traj", 1, True),
        ][:n_cases]
        n_steps = 0
        lines: list[str] = []
        rows: list[results.Row] = []
        for n, (kinds, workers, clouds) in enumerate(cases):
            db = _indexed(sources, root / f"case{n}", clouds, n_files)
            args = ("features", "--db", str(db), "--kind", kinds, "--workers", str(workers))
            start = time.perf_counter()
            out = _knotlog(*args)
            wall_s = time.perf_counter() - start
            n_steps = int(re.findall(r"^steps\s+(\d+)", out, re.M)[0])
            reported = re.findall(r"^steps/s\s+(\S+)", out, re.M)[0]
            start = time.perf_counter()
            again = _knotlog(*args)
            again_s = time.perf_counter() - start
            assert re.search(r"^computed\s+0 ", again, re.M), again
            source = "index clouds table" if clouds else "MCAP files"
            cells = [kinds, str(workers), source, f"{wall_s:.2f}", f"{n_steps / wall_s:.1f}"]
            lines.append(_row([*cells, reported, f"{again_s:.2f}"]))
            case = f"knotlog features --kind {kinds} --workers {workers}, clouds from {source}"
            rows.append(row(f"{case}: steps/s, whole process", n_steps / wall_s, "1/s"))
            if reported != "-":  # "-": nothing to compute
                rows.append(row(f"{case}: steps/s, as reported", float(reported), "1/s"))
            rows.append(row(f"{case}: re-run, 0 computed", again_s, "s"))
    print(f"`knotlog features` on {n_files} recorded episodes ({n_steps} steps)\n")
    print(_row(["--kind", "--workers", "clouds from", "process s", "steps/s (process)",
                "steps/s (command)", "re-run s (0 computed)"]))  # fmt: skip
    print(_row(["---", "---:", "---", "---:", "---:", "---:", "---:"]))
    print("\n".join(lines))
    print()
    what = f"{n_files} copies of {len(sources)} recorded episodes"
    return [row("knotlog features: steps", n_steps, "steps", what=what), *rows]


# Sizes, each a positive count: (option, default, what it counts); None: all of them.
SIZES = (
    ("--steps", N_STEPS, "synthetic steps per timing"),
    ("--repeats", REPEATS, "timed runs, of which the median"),
    ("--points", VFH_POINTS, "points of the VFH comparison's cloud"),
    ("--files", COMMAND_FILES, "copies indexed per `knotlog features` case"),
    ("--cases", None, "the first N of the 6 `knotlog features` cases"),
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.features", description=__doc__)
    for option, default, what in SIZES:
        shown = "all" if default is None else f"{default:,}"
        parser.add_argument(option, type=int, default=default, metavar="N",
                            help=f"{what} (default: {shown})")  # fmt: skip
    parser.add_argument("--source", type=Path, metavar="DIR",
                        help="episode files to copy (default: 3 recorded now)")  # fmt: skip
    results.add_option(parser)
    args = parser.parse_args(argv)
    for option, _, _ in SIZES:
        value = getattr(args, option[2:])
        if value is not None and value <= 0:
            parser.error(f"{option} must be positive, got {value}")
    rows = bench_steps(args.steps, args.repeats) + bench_vfh(args.points, args.repeats)
    rows += bench_command(args.source, args.files, args.cases)
    results.report("features", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
