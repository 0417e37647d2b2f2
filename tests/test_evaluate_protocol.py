"""The evaluation's parts on arrays: the paper's splits, the max-category column, the
exact fast path, block scaling, the interval and the permutation control."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from sklearn.model_selection import GridSearchCV, StratifiedKFold

from knotlog.analysis.evaluate import controls, nested, paper
from knotlog.analysis.evaluate.fits import Runner
from knotlog.analysis.evaluate.prepared import Prepared, majority_error, strata
from knotlog.analysis.evaluate.settings import PAPER_90_10_C, PAPER_LOOCV_C, EvaluationSettings
from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.scaling import BlockScaler
from knotlog.analysis.learn.search import GramGridSearch
from knotlog.analysis.learn.span import span_coordinates
from knotlog.analysis.learn.svm import make_gram_svm, make_svm


class Bar:
    def __init__(self) -> None:
        self.done = 0

    def advance(self, n: int = 1) -> None:
        self.done += n


def clusters(
    n: int, d: int, classes: int, *, seed: int, noise: float = 1.0, majority: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy class clusters; the first `majority` steps are all of class c0."""
    rng = np.random.default_rng(seed)
    y = np.array([f"c{i % classes}" for i in rng.permutation(n)])
    y[:majority] = "c0"
    centres = rng.normal(size=(classes, d))
    X = centres[[int(c[1:]) for c in y]] + noise * rng.normal(size=(n, d))
    return X, y


@pytest.mark.parametrize("n_steps", [297, 305, 41])
def test_the_paper_protocol_has_twenty_90_10_splits_and_one_split_per_step_for_loocv(
    n_steps: int,
) -> None:
    rows = paper.trials(n_steps, seed=0)
    assert [(p, C) for p, C, _ in rows] == [("90-10", C) for C in PAPER_90_10_C] + [
        ("loocv", C) for C in PAPER_LOOCV_C
    ]
    ninety_ten = rows[0][2]
    assert len(ninety_ten) == 20
    for train, test in ninety_ten:
        assert len(test) == int(np.ceil(0.1 * n_steps))
        assert len(train) == n_steps - len(test)
        assert set(train).isdisjoint(test) and len(set(train) | set(test)) == n_steps
    assert all(r[2] is ninety_ten for r in rows[:3])  # every C on the same splits
    loocv = rows[3][2]
    assert len(loocv) == n_steps and sorted(int(t[0]) for _, t in loocv) == list(range(n_steps))
    assert paper.n_fits(n_steps, 2) == 2 * (3 * 20 + 2 * n_steps)


def test_the_splits_depend_on_the_seed_only() -> None:
    a = paper.ninety_ten_splits(100, 3)
    b = paper.ninety_ten_splits(100, 3)
    c = paper.ninety_ten_splits(100, 4)
    assert all((x[1] == y[1]).all() for x, y in zip(a, b, strict=True))
    assert any((x[1] != y[1]).any() for x, y in zip(a, c, strict=True))


def test_the_max_category_column_is_the_error_of_always_guessing_the_majority_class() -> None:
    X, y = clusters(60, 5, 3, seed=1, noise=0.3, majority=25)
    data = Prepared("traj", X, (Block("traj", 0, 5),), 5)
    rows = paper.run({"traj": data}, y, EvaluationSettings(seed=2), Runner(Bar()))
    for row, (_, _, splits) in zip(rows, paper.trials(len(y), 2), strict=True):
        expected = []
        for train, test in splits:
            guess = Counter(y[train].tolist()).most_common(1)[0][0]
            expected.append(np.mean(y[test] != guess))
        assert row.max_category == pytest.approx(np.mean(expected))
        if row.C >= 0.1:  # the clusters are learnable (small C underfits 5 features)
            assert row.errors["traj"] < row.max_category


def test_majority_ties_go_to_the_first_label_in_sorted_order() -> None:
    assert majority_error(np.array(["b", "a", "b", "a"]), np.array(["a", "b"])) == 0.5
    assert majority_error(np.array(["b", "a", "b", "a"]), np.array(["a", "a"])) == 0.0


def test_span_coordinates_give_the_same_svm_decisions_as_the_raw_features() -> None:
    X, y = clusters(40, 600, 3, seed=3, noise=3.0)
    X[:, :300] *= 50.0
    blocks = (Block("a", 0, 300), Block("b", 300, 600))
    R, reduced = span_coordinates(X, blocks)
    assert R.shape == (40, 80) and [b.n_features for b in reduced] == [300, 300]
    np.testing.assert_allclose(
        R[:, :40] @ R[:, :40].T, X[:, :300] @ X[:, :300].T, rtol=1e-9, atol=1e-6
    )
    train, test = np.arange(30), np.arange(30, 40)
    for C in (1e-4, 1e-2, 1.0):
        raw = make_svm(C, blocks).fit(X[train], y[train])
        fast = make_svm(C, reduced).fit(R[train], y[train])
        np.testing.assert_array_equal(raw.predict(X[test]), fast.predict(R[test]))
        np.testing.assert_allclose(
            raw.decision_function(X[test]), fast.decision_function(R[test]), rtol=1e-6, atol=1e-8
        )


def test_block_scaling_gives_each_block_unit_rms_from_the_training_part_only() -> None:
    X = np.hstack([np.full((4, 2), 10.0), np.full((4, 3), 0.5)])
    scaler = BlockScaler([(0, 2), (2, 5)]).fit(X[:2])
    np.testing.assert_allclose(scaler.scale_, [0.1, 0.1, 2.0, 2.0, 2.0])
    np.testing.assert_allclose(scaler.transform(X * 2)[0], [2.0, 2.0, 2.0, 2.0, 2.0])
    with pytest.raises(ValueError, match="do not tile"):
        BlockScaler([(0, 2)]).fit(X)


def test_the_corrected_interval_is_wider_than_the_naive_one_and_contains_the_mean() -> None:
    values = np.array([0.2, 0.25, 0.3, 0.22, 0.28])
    interval = nested.corrected_interval(values, test_share=0.2)
    naive = 2.776 * values.std(ddof=1) / np.sqrt(5)
    assert interval.low < values.mean() < interval.high
    assert interval.high - values.mean() > naive


def test_rare_classes_are_stratified_with_the_majority() -> None:
    y = np.array(["a"] * 5 + ["b"] * 3 + ["c"])
    assert strata(y, 2).tolist() == ["a"] * 5 + ["b"] * 3 + ["a"]


def test_on_shuffled_labels_the_pipeline_comes_out_near_the_max_category_error() -> None:
    X, y = clusters(90, 20, 3, seed=5, noise=0.8, majority=30)
    data = {"traj": Prepared("traj", X, (Block("traj", 0, 20),), 20)}
    settings = EvaluationSettings(outer_repeats=1, permutations=3, C_grid=(0.01, 1.0), seed=1)
    real = nested.run_one(
        data["traj"], y, nested.outer_splits(y, settings, 1), settings, Runner(Bar())
    )
    control = controls.run(data, y, settings, Runner(Bar()))["traj"]
    assert real.error < 0.2 < real.max_category
    assert abs(control.error - control.max_category) < 0.12
    assert len(control.errors) == 3
    assert control.n_steps == 90


def test_on_a_large_dataset_the_control_runs_on_a_stratified_subset_of_its_steps() -> None:
    X, y = clusters(150, 20, 3, seed=5, noise=0.8, majority=50)
    data = {"traj": Prepared("traj", X, (Block("traj", 0, 20),), 20)}
    settings = EvaluationSettings(
        outer_repeats=1, permutations=2, C_grid=(0.01, 1.0), seed=1, permutation_max_steps=60
    )
    rows = controls.control_steps(y, settings)
    assert len(rows) == 60 and np.all(np.diff(rows) > 0)
    full, part = np.unique(y, return_counts=True), np.unique(y[rows], return_counts=True)
    assert full[0].tolist() == part[0].tolist()
    np.testing.assert_allclose(part[1] / 60, full[1] / 150, atol=0.02)
    control = controls.run(data, y, settings, Runner(Bar()))["traj"]
    assert control.n_steps == 60
    assert abs(control.error - control.max_category) < 0.15
    np.testing.assert_array_equal(rows, controls.control_steps(y, settings))


@pytest.mark.parametrize("seed", [3, 11])
def test_the_shared_gram_grid_search_chooses_and_predicts_as_grid_search_cv(seed: int) -> None:
    X, y = clusters(120, 30, 4, seed=seed, noise=2.5, majority=20)
    blocks = (Block("a", 0, 20), Block("b", 20, 30))
    grid = (1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0)
    train, test = np.arange(90), np.arange(90, 120)
    inner = StratifiedKFold(5, shuffle=True, random_state=seed)
    ours = GramGridSearch(grid, blocks, inner).fit(X[train], y[train])
    theirs = GridSearchCV(
        make_gram_svm(grid[0], blocks), {"svm__C": list(grid)}, cv=inner, scoring="accuracy"
    ).fit(X[train], y[train])
    assert ours.best_params_ == theirs.best_params_
    np.testing.assert_array_equal(
        ours.cv_results_["mean_test_score"], theirs.cv_results_["mean_test_score"]
    )
    np.testing.assert_array_equal(ours.predict(X[test]), theirs.predict(X[test]))
    np.testing.assert_array_equal(
        ours.decision_function(X[test]), theirs.decision_function(X[test])
    )


def test_the_gram_svm_fits_what_libsvms_linear_kernel_fits() -> None:
    X, y = clusters(60, 40, 4, seed=7, noise=2.0)
    blocks = (Block("a", 0, 40),)
    train, test = np.arange(45), np.arange(45, 60)
    for C in (1e-3, 0.1, 10.0):
        linear = make_svm(C, blocks).fit(X[train], y[train])
        gram = make_gram_svm(C, blocks).fit(X[train], y[train])
        np.testing.assert_array_equal(linear.predict(X[test]), gram.predict(X[test]))
        np.testing.assert_allclose(
            linear.decision_function(X[test]), gram.decision_function(X[test]), atol=1e-9
        )
