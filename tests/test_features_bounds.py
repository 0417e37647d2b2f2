"""Bounded feature parameters (issue 20): every transformer parameter has a range that
`fit` enforces before allocating, a parameter set whose step would not fit in
`MAX_STEP_BYTES` is refused in one line, and `knotlog features --param` with a huge value
is one line and exit 1 under a memory cap (before: MemoryError after gigabytes). The
shape context is binned in chunks of frames, which changes no value."""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from knotlog_runner import MEMORY_CAP, run_knotlog

from knotlog.analysis.feature_kinds import KINDS
from knotlog.analysis.features import TrajectoryShapeContext, VFHBaseline, transformers
from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.constraints import MAX_STEP_BYTES
from knotlog.analysis.features.synthetic import synthetic_step

SAMPLE = synthetic_step(0, n_points=300)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_parameter_of_every_transformer_has_a_range(kind: str) -> None:
    estimator = KINDS[kind].new()
    assert set(estimator._parameter_ranges) == set(estimator.get_params(deep=False))
    estimator.fit([SAMPLE])  # the defaults are within them


# Values that would allocate gigabytes without the ranges are tried in a capped process
# only (test_features_refuses_huge_parameters_in_one_line_under_a_memory_cap).
@pytest.mark.parametrize(
    ("kind", "params", "message"),
    [
        ("tsc", {"T": 0}, "T must be an integer in [1, 1000], got 0"),
        ("tsc", {"T": 1001, "n_radial": 1}, "T must be an integer in [1, 1000], got 1001"),
        ("tsc", {"T": True}, "T must be an integer in [1, 1000], got True"),
        ("tsc", {"T": 2.0}, "T must be an integer in [1, 1000], got 2.0"),
        ("tsc", {"n_radial": 1001, "T": 1}, "n_radial must be an integer in [1, 1000], got 1001"),
        ("tsc", {"n_azimuth": "12"}, "n_azimuth must be an integer in [1, 1000], got '12'"),
        ("tsc", {"r_min": 1e-300}, "r_min must be a number in [1e-06, 10], got 1e-300"),
        ("tsc", {"r_max": math.inf}, "r_max must be a number in [1e-06, 10], got inf"),
        ("tsc", {"density_radius": math.nan}, "density_radius must be a number"),
        ("tsc", {"pooling": "median"}, "pooling must be one of None, 'max', 'mean'"),
        ("tsc", {"grippers": ("left",) * 9}, "grippers must be a sequence of 1 to 8 distinct"),
        ("tsc", {"grippers": ("x" * 65,)}, "names of 1 to 64 characters, got ('xxxxxx"),
        ("tsc_max", {"grippers": "left"}, "grippers must be a sequence"),
        ("traj", {"n_deltas": 1001}, "n_deltas must be an integer in [1, 1000], got 1001"),
        ("vfh", {"normal_radius": 11.0}, "normal_radius must be a number in [1e-06, 10]"),
    ],
)
def test_a_parameter_outside_its_range_is_refused_at_fit_in_one_line(
    kind: str, params: dict[str, Any], message: str
) -> None:
    estimator = KINDS[kind].new(**params)  # scikit-learn's way: __init__ only stores
    with pytest.raises(ValueError) as error:
        estimator.fit([SAMPLE])
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_long_value_is_shortened_in_the_message() -> None:
    with pytest.raises(ValueError) as error:
        TrajectoryShapeContext(T=list(range(10**5))).fit([])  # type: ignore[arg-type]
    assert len(str(error.value)) < 200


def test_a_step_too_large_for_the_memory_limit_is_refused_before_allocating() -> None:
    # Each parameter is within its range; their product is not: 2 x 500 x 1,980 values.
    estimator = TrajectoryShapeContext(T=500)
    tracemalloc.start()
    try:
        with pytest.raises(ValueError) as error:
            estimator.fit([SAMPLE])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(error.value) == (
        "T=500, n_radial=15, n_elevation=11, n_azimuth=12, grippers=('left', 'right') make "
        "1,980,000 values per step, about 272 MiB to lay out and compute, over the "
        "256 MiB limit"
    )
    assert peak < 1 << 20
    fitted = TrajectoryShapeContext(T=400).fit([SAMPLE])  # 1.58 M values: within
    assert fitted.n_features_out_ * 144 <= MAX_STEP_BYTES


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (["tsc.T=1000000000"], "T must be an integer in [1, 1000], got 1000000000"),
        (["tsc.n_radial=100000000"], "n_radial must be an integer in [1, 1000], got 100000000"),
        (["tsc.T=1000", "tsc.n_radial=1000"], "make 264,000,000 values per step, about 35.4 GiB"),
    ],
)
def test_features_refuses_huge_parameters_in_one_line_under_a_memory_cap(
    tmp_path: Path, params: list[str], message: str
) -> None:
    options = [item for p in params for item in ("--param", p)]
    db = str(tmp_path / "index.duckdb")  # the parameters are checked before the index
    done = run_knotlog("features", "--db", db, "--kind", "tsc", *options, memory_cap=MEMORY_CAP)
    assert done.returncode == 1, done.stderr
    assert done.stderr.startswith("knotlog: invalid tsc parameters: ") and message in done.stderr
    assert done.stderr.count("\n") == 1 and "MemoryError" not in done.stderr


@pytest.mark.parametrize("pooling", [None, "max", "mean"])
def test_binning_in_chunks_of_frames_changes_no_value(
    monkeypatch: pytest.MonkeyPatch, pooling: str | None
) -> None:
    samples = [synthetic_step(seed, kind=seed % 3, n_points=400) for seed in range(3)]
    estimator = TrajectoryShapeContext(T=4, pooling=pooling).fit(samples)
    whole = estimator.transform(samples)
    monkeypatch.setattr(transformers, "WORK_BYTES", 1)  # one frame at a time
    np.testing.assert_array_equal(estimator.transform(samples), whole)


def test_pooling_every_pose_of_a_fine_layout_stays_within_the_working_memory() -> None:
    # 100,000 bins, pooled over every recorded pose (about 90 per gripper): without the
    # chunks, 180 histograms of 100,000 bins and their copies were held at once (280 MB).
    estimator = TrajectoryShapeContext(T=1, pooling="max", n_radial=1000, n_elevation=10)
    estimator.set_params(n_azimuth=10).fit([SAMPLE])
    tracemalloc.start()
    try:
        estimator.transform([SAMPLE])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 80 << 20, peak  # WORK_BYTES (64 MiB) and the layout


def test_vfh_and_the_trajectory_part_count_their_values_without_a_layout() -> None:
    for estimator in (VFHBaseline(n_deltas=7), KINDS["traj"].new(n_deltas=3, grippers=("left",))):
        assert isinstance(estimator, StepFeatures)
        estimator.fit([SAMPLE])
        assert (
            estimator._n_values()
            == estimator.n_features_out_
            == len(estimator.get_feature_names_out())
        )
