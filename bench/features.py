"""Feature benchmarks: TSC time per step at the defaults, and VFH against PCL's tool.

`python -m bench.features` (part of `just bench`). Synthetic steps (analysis.features.
synthetic): a ~1,000-point rope cloud, a 1.5 s trajectory at 60 Hz per gripper. The VFH
comparison runs `vfh` and `pcl_vfh_estimation` on the same 50,000-point cloud in this run;
PCL's figure is its whole process (start, read the ASCII PCD, compute, write), which is
what replacing it saves, with the compute time the tool itself reports alongside.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from analysis.features import (
    TrajectoryOnly,
    TrajectoryShapeContext,
    VFHBaseline,
    estimate_normals,
    vfh,
)
from analysis.features.base import StepFeatures
from analysis.features.pcl import pcl_vfh, vfh_tool
from analysis.features.synthetic import rope_cloud, synthetic_step

TSC_TARGET_MS = 10.0
N_STEPS = 40
REPEATS = 5


def _median_s(run: Callable[[], object], repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def per_step_ms(estimator: StepFeatures, n_points: int = 1000) -> float:
    steps = [synthetic_step(seed, seed % 3, n_points) for seed in range(N_STEPS)]
    estimator.fit(steps)
    estimator.transform(steps[:2])  # warm up (imports, caches)
    return 1e3 * _median_s(lambda: estimator.transform(steps)) / N_STEPS


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def bench_steps() -> None:
    print("Features per step (1,000-point cloud, both grippers, median of 5 runs of 40 steps)\n")
    print(_row(["feature set", "output size", "ms / step", "target"]))
    print(_row(["---", "---:", "---:", "---"]))
    cases: list[tuple[str, StepFeatures, str]] = [
        ("TSC, defaults (T=10, 15x11x12)", TrajectoryShapeContext(), f"<= {TSC_TARGET_MS:g} ms"),
        ("TSC, pooling='max' (every pose)", TrajectoryShapeContext(pooling="max"), ""),
        ("TSC, pooling='mean' (every pose)", TrajectoryShapeContext(pooling="mean"), ""),
        ("VFH baseline (normals + VFH + trajectory)", VFHBaseline(), ""),
        ("trajectory only", TrajectoryOnly(), ""),
    ]
    for name, estimator, target in cases:
        ms = per_step_ms(estimator)
        verdict = f"{target} ({'met' if ms <= TSC_TARGET_MS else 'MISSED'})" if target else ""
        print(_row([name, f"{estimator.n_features_out_:,}", f"{ms:.2f}", verdict]))
    print()


def bench_vfh(n_points: int = 50_000) -> None:
    cloud = rope_cloud(np.random.default_rng(0), n_points)
    camera = np.zeros(3)  # PCL's tool always uses the viewpoint (0, 0, 0)
    normals = estimate_normals(cloud, 0.012, camera).astype(np.float32)
    ours_s = _median_s(lambda: vfh(cloud, normals, camera))
    print(f"VFH on the same {n_points:,}-point cloud (median of {REPEATS})\n")
    print(_row(["implementation", "ms", "PCL process / this"]))
    print(_row(["---", "---:", "---:"]))
    if vfh_tool() is None:
        print(_row(["analysis.features.vfh (numpy)", f"{1e3 * ours_s:.1f}", "-"]))
        print("\npcl_vfh_estimation is not installed (Debian pcl-tools): no comparison.")
        return
    runs = [pcl_vfh(cloud, normals) for _ in range(REPEATS)]
    pcl_s = statistics.median(run.wall_s for run in runs)
    equal = np.allclose(runs[0].values, vfh(cloud, normals, camera), rtol=0, atol=1e-3)
    print(_row(["analysis.features.vfh (numpy, in process)", f"{1e3 * ours_s:.1f}", "1.00"]))
    print(_row(["pcl_vfh_estimation, whole process", f"{1e3 * pcl_s:.1f}",
                f"{pcl_s / ours_s:.2f}"]))  # fmt: skip
    computes = [run.compute_ms for run in runs if run.compute_ms is not None]
    if computes:
        compute_ms = statistics.median(computes)
        print(_row(["  of which PCL's compute (its own report)", f"{compute_ms:.1f}",
                    f"{compute_ms / (1e3 * ours_s):.2f}"]))  # fmt: skip
    print(f"\nbins equal to PCL's (atol 1e-3): {equal}; target: not slower than PCL's process: "
          f"{'met' if ours_s <= pcl_s else 'MISSED'}")  # fmt: skip


def main() -> None:
    bench_steps()
    bench_vfh()


if __name__ == "__main__":
    main()
