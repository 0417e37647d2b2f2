"""The transformers follow scikit-learn's conventions and work in Pipeline/cross_validate.

scikit-learn's estimator checks feed 2-D arrays, so only those that need no data apply
(`API_CHECKS`); the array-based ones that matter (fit leaves parameters alone, fit is
idempotent, pickling, unfitted use) are re-done here on StepSample lists.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import sklearn.utils.estimator_checks as checks
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import StratifiedKFold, cross_validate
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from knotlog.analysis.features import (
    StepSample,
    TrajectoryOnly,
    TrajectoryShapeContext,
    VFHBaseline,
)
from knotlog.analysis.features.synthetic import synthetic_step

ESTIMATORS: list[Callable[[], Any]] = [
    lambda: TrajectoryShapeContext(T=3),
    lambda: TrajectoryShapeContext(T=3, pooling="max"),
    lambda: TrajectoryShapeContext(T=3, pooling="mean"),
    VFHBaseline,
    lambda: TrajectoryOnly(n_deltas=4),
]
IDS = ["tsc", "tsc-max", "tsc-mean", "vfh", "traj"]
API_CHECKS = [
    "check_no_attributes_set_in_init",
    "check_get_params_invariance",
    "check_set_params",
    "check_parameters_default_constructible",
    "check_estimator_repr",
    "check_do_not_raise_errors_in_init_or_set_params",
    "check_estimator_cloneable",
    "check_estimator_tags_renamed",
    "check_valid_tag_types",
    "check_mixin_order",
    "check_transformers_unfitted",
    "check_get_feature_names_out_error",
]
SAMPLES = [synthetic_step(seed, kind=seed % 3, n_points=300) for seed in range(30)]
LABELS = np.array([seed % 3 for seed in range(30)])


@pytest.mark.parametrize("make", ESTIMATORS, ids=IDS)
@pytest.mark.parametrize("check", API_CHECKS)
def test_sklearn_api_checks(make: Callable[[], Any], check: str) -> None:
    estimator = make()
    getattr(checks, check)(type(estimator).__name__, estimator)


@pytest.mark.parametrize("make", ESTIMATORS, ids=IDS)
def test_fit_transform_conventions(make: Callable[[], Any]) -> None:
    estimator = make()
    params = estimator.get_params()
    with pytest.raises(NotFittedError):
        estimator.transform(SAMPLES[:2])
    assert estimator.fit(SAMPLES[:5], LABELS[:5]) is estimator
    assert estimator.get_params() == params  # fit leaves parameters alone
    first = estimator.transform(SAMPLES[:5])
    assert first.shape == (5, estimator.n_features_out_) and first.dtype == np.float64
    assert np.array_equal(estimator.fit(SAMPLES[5:9]).transform(SAMPLES[:5]), first)
    again = pickle.loads(pickle.dumps(estimator))
    assert np.array_equal(again.transform(SAMPLES[:5]), first)
    assert estimator.transform([]).shape == (0, estimator.n_features_out_)
    assert len(estimator.get_feature_names_out()) == estimator.n_features_out_
    assert np.array_equal(clone(estimator).fit_transform(SAMPLES[:5]), first)


def test_default_layout() -> None:
    tsc = TrajectoryShapeContext().fit(SAMPLES)
    assert tsc.n_features_out_ == 2 * 10 * 1980  # [left poses..., right poses...]
    names = tsc.get_feature_names_out()
    assert names[0] == "tsc_left_t0_r0_e0_a0" and names[-1] == "tsc_right_t9_r14_e10_a11"
    assert VFHBaseline().fit(SAMPLES).n_features_out_ == 308 + 2 * 31
    only = TrajectoryOnly().fit(SAMPLES)
    assert only.n_features_out_ == 2 * 31
    assert only.get_feature_names_out()[-1] == "traj_right_centroid_distance"


@pytest.mark.parametrize("make", ESTIMATORS, ids=IDS)
def test_a_gripper_without_samples_is_zeros_and_the_layout_holds(make: Callable[[], Any]) -> None:
    full = SAMPLES[0]
    one_handed = StepSample(
        full.points_in_world, full.camera_position, {"right": full.trajectories["right"]}
    )
    estimator = make().fit([full])
    both, right_only = estimator.transform([full, one_handed])
    names = estimator.get_feature_names_out()
    left = np.array(["_left_" in name for name in names])
    assert np.all(right_only[left] == 0) and np.any(both[left] != 0)
    np.testing.assert_array_equal(right_only[~left], both[~left])


def test_pipeline_and_cross_validate_on_step_samples() -> None:
    pipeline = Pipeline(
        [
            ("tsc", TrajectoryShapeContext(T=4)),
            ("scale", StandardScaler()),
            ("svm", SVC(kernel="linear", C=1.0)),
        ]
    )
    folds = StratifiedKFold(n_splits=3, shuffle=True, random_state=0)
    scores = cross_validate(pipeline, SAMPLES, LABELS, cv=folds)
    assert (
        scores["test_score"].mean() > 0.6
    )  # chance: 1/3; grasps at an end, the middle, the other end
    tuned = clone(pipeline).set_params(tsc__pooling="max", tsc__T=2, svm__C=1.0)
    assert tuned.get_params()["tsc__pooling"] == "max"
    assert tuned.fit(SAMPLES, LABELS).predict(SAMPLES[:3]).shape == (3,)
    for baseline in (VFHBaseline(), TrajectoryOnly()):
        steps: list[tuple[str, BaseEstimator]] = [
            ("features", baseline),
            ("scale", StandardScaler()),
            ("svm", SVC(kernel="linear")),
        ]
        assert cross_validate(Pipeline(steps), SAMPLES, LABELS, cv=folds)["test_score"].size == 3


@pytest.mark.parametrize(
    ("estimator", "message"),
    [
        (TrajectoryShapeContext(T=0), "T must be"),
        (TrajectoryShapeContext(pooling="median"), "pooling must be"),
        (TrajectoryShapeContext(r_min=1.0, r_max=0.5), "r_min < r_max"),
        (TrajectoryShapeContext(density_radius=0), "density_radius"),
        (TrajectoryShapeContext(grippers="left"), "grippers"),  # type: ignore[arg-type]
        (TrajectoryOnly(grippers=("left", "left")), "distinct"),
        (VFHBaseline(normal_radius=-1.0), "normal_radius"),
        (TrajectoryOnly(n_deltas=1.5), "n_deltas"),  # type: ignore[arg-type]
    ],
)
def test_bad_parameters_fail_at_fit(estimator: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        estimator.fit(SAMPLES[:1])


def test_input_must_be_step_samples() -> None:
    with pytest.raises(TypeError, match="sequence of StepSample"):
        TrajectoryOnly().fit(np.zeros((3, 4)))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="single StepSample"):
        TrajectoryOnly().fit(SAMPLES[0])  # type: ignore[arg-type]
