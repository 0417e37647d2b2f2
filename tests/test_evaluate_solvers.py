"""The two solvers of `knotlog evaluate`: LIBSVM's exact path and LIBLINEAR's scalable
one. The choice (`--solver`, auto by step count), the scalable classifier itself (LIBSVM's
one-vs-one voting, the same numbers as scikit-learn's LinearSVC, dense and sparse alike),
and the report naming the path that fitted each table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from knotlog_runner import knotlog
from learn_support import synthetic_index
from scipy import sparse
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.svm import LinearSVC

from knotlog.analysis.evaluate import nested
from knotlog.analysis.evaluate.fits import Runner
from knotlog.analysis.evaluate.prepared import Prepared
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn import solvers
from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.linear import make_linear_svm, root_mean_square_norm
from knotlog.analysis.learn.search import LinearGridSearch
from knotlog.analysis.learn.solvers import LIBLINEAR, LIBSVM, LinearSettings
from knotlog.analysis.model import modelfile
from knotlog.analysis.model.prediction import classify
from knotlog.analysis.model.train import train

FAST = ("--repeats", "1", "--permutations", "1", "--progress", "never")


class Bar:
    def advance(self, n: int = 1) -> None:
        pass


def histograms(n: int, *, seed: int, classes: int = 4) -> tuple[sparse.csr_matrix, np.ndarray]:
    """Separable sparse histograms: each class fills its own 10 of 400 bins, at random
    heights, plus a shared bin; about 3 % of the values are non-zero."""
    rng = np.random.default_rng(seed)
    codes = rng.permutation(np.arange(n) % classes)
    X = np.zeros((n, 400))
    for i, c in enumerate(codes):
        X[i, 10 * c : 10 * c + 10] = rng.uniform(0.5, 1.5, 10)
        X[i, 399] = 1.0
    return sparse.csr_matrix(X), np.array([f"c{c}" for c in codes])


def test_auto_picks_liblinear_from_the_threshold_on_and_table_1_keeps_libsvm() -> None:
    at = solvers.LIBLINEAR_FROM_STEPS
    assert solvers.resolve("auto", at - 1, liblinear_from_steps=at) == LIBSVM
    assert solvers.resolve("auto", at, liblinear_from_steps=at) == LIBLINEAR
    assert solvers.resolve("libsvm", 10 * at, liblinear_from_steps=at) == LIBSVM
    assert solvers.resolve("liblinear", 10, liblinear_from_steps=at) == LIBLINEAR
    settings = EvaluationSettings(liblinear_from_steps=100)
    assert (settings.fit_solver(99), settings.fit_solver(100)) == (LIBSVM, LIBLINEAR)
    assert settings.paper_solver() == LIBSVM  # whatever the steps, unless forced
    assert EvaluationSettings(solver="liblinear").paper_solver() == LIBLINEAR


def test_the_solver_and_its_parameters_are_part_of_the_settings_hash() -> None:
    described = EvaluationSettings(solver="liblinear").as_json()
    assert described["solver"] == "liblinear"
    assert described["liblinear"] == {
        "loss": "hinge",
        "tol": 0.1,
        "max_iter": 100,
        "intercept_scaling": 1.0,
        "random_state": 0,
    }
    assert described != EvaluationSettings(liblinear=LinearSettings(tol=0.01)).as_json()


def test_each_pair_is_scikit_learns_linear_svc_on_the_pairs_steps() -> None:
    X, y = histograms(60, seed=0)
    blocks = (Block("h", 0, 400),)
    pipe = make_linear_svm(0.1, blocks).fit(X, y)
    svm, Z = pipe["svm"], pipe["scale"].transform(X)
    rows = np.flatnonzero((y == "c1") | (y == "c3"))
    reference = LinearSVC(
        C=0.1,
        loss="hinge",
        dual=True,
        tol=0.1,
        intercept_scaling=root_mean_square_norm(blocks),
        random_state=0,
    ).fit(Z[rows], (y[rows] == "c1").astype(int))
    pair = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)].index((1, 3))
    assert np.array_equal(svm.coef_[pair], reference.coef_[0])
    assert svm.intercept_[pair] == reference.intercept_[0]
    assert (svm.pairwise_decisions(Z[rows])[:, pair] > 0).tolist() == (y[rows] == "c1").tolist()


def test_dense_and_sparse_features_give_the_same_predictions() -> None:
    X, y = histograms(80, seed=1)
    blocks = (Block("a", 0, 200), Block("b", 200, 400))
    dense = make_linear_svm(0.01, blocks).fit(X.toarray(), y)
    csr = make_linear_svm(0.01, blocks).fit(X, y)
    X_new, _ = histograms(40, seed=2)
    assert dense.predict(X_new.toarray()).tolist() == csr.predict(X_new).tolist()
    np.testing.assert_allclose(dense["svm"].coef_, csr["svm"].coef_, rtol=1e-9, atol=1e-12)


def test_votes_go_to_the_first_class_on_a_tie_as_in_libsvm() -> None:
    X, y = histograms(40, seed=3, classes=3)
    svm = make_linear_svm(1.0, (Block("h", 0, 400),)).fit(X, y)["svm"]
    svm.coef_[:] = 0.0
    svm.intercept_[:] = [1.0, -1.0, 1.0]  # c0 beats c1, c2 beats c0, c1 beats c2: 1 vote each
    assert set(svm.predict(np.zeros((3, 400))).tolist()) == {"c0"}


@pytest.mark.parametrize("sparse_input", [False, True])
def test_the_linear_grid_search_chooses_and_predicts_as_grid_search_cv(sparse_input: bool) -> None:
    X, y = histograms(90, seed=5)
    noisy = X.toarray() + np.random.default_rng(5).uniform(0, 1.2, X.shape) * (X.toarray() == 0)
    X = sparse.csr_matrix(noisy) if sparse_input else noisy  # classes overlap a little
    blocks = (Block("a", 0, 300), Block("b", 300, 400))
    grid = (1e-5, 1e-3, 0.1, 10.0)
    inner = StratifiedKFold(4, shuffle=True, random_state=1)
    ours = LinearGridSearch(grid, blocks, inner).fit(X[:70], y[:70])
    theirs = GridSearchCV(
        make_linear_svm(grid[0], blocks), {"svm__C": list(grid)}, cv=inner, scoring="accuracy"
    ).fit(X[:70], y[:70])
    assert ours.best_params_ == theirs.best_params_
    np.testing.assert_array_equal(
        ours.cv_results_["mean_test_score"], theirs.cv_results_["mean_test_score"]
    )
    np.testing.assert_array_equal(ours.decision_function(X[70:]), theirs.decision_function(X[70:]))


def test_the_scalable_path_separates_separable_histograms_in_nested_cross_validation() -> None:
    X, y = histograms(60, seed=4)
    data = Prepared("tsc", X, (Block("h", 0, 400),), 400, LIBLINEAR)
    settings = EvaluationSettings(outer_repeats=1, solver="liblinear")
    result = nested.run_one(data, y, nested.outer_splits(y, settings, 1), settings, Runner(Bar()))
    assert result.error == 0.0 and result.max_category == pytest.approx(0.75)
    assert sum(result.chosen_C.values()) == settings.outer_folds


@pytest.fixture(scope="module")
def index(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("solvers") / "index.duckdb"
    synthetic_index(db, "traj", n_steps=24, seed=2)
    return db


def test_the_report_names_the_solver_of_each_table(
    index: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    options = ("evaluate", "--db", str(index), "--features", "traj", *FAST)
    done = knotlog(capsys, *options, "--out", str(tmp_path / "ll"), "--solver", "liblinear")
    assert done.code == 0, done.err
    report = json.loads((tmp_path / "ll" / "report.json").read_text())
    assert report["solvers"] == {"paper_protocol": "liblinear", "nested": "liblinear"}
    assert report["settings"]["solver"] == "liblinear"
    markdown = (tmp_path / "ll" / "report.md").read_text()
    assert markdown.count("fitted by LIBLINEAR (the scalable path") == 2
    assert "The scalable path (LIBLINEAR) and how it differs from LIBSVM's" in markdown
    assert (
        knotlog(capsys, *options, "--out", str(tmp_path / "auto"), "--protocol", "paper").code == 0
    )
    auto = json.loads((tmp_path / "auto" / "report.json").read_text())
    assert auto["solvers"] == {"paper_protocol": "libsvm"}  # auto on 24 steps
    assert "how it differs" not in (tmp_path / "auto" / "report.md").read_text()


def test_an_unknown_solver_is_a_one_line_usage_error(
    index: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    done = knotlog(capsys, "evaluate", "--db", str(index), "--solver", "sgd")
    assert done.code == 2
    assert "--solver: invalid choice: 'sgd'" in done.err and done.err.count("\n") == 1


def test_a_model_trained_by_liblinear_loads_and_classifies_as_its_pipeline(tmp_path: Path) -> None:
    db = tmp_path / "index.duckdb"
    X, _ = synthetic_index(db, "vfh", n_steps=40, seed=4)
    trained = train(db, "vfh", 0.01, EvaluationSettings(solver="liblinear"))
    assert trained.model.selection["solver"] == "liblinear"
    assert trained.model.selection["liblinear"]["loss"] == "hinge"
    path = tmp_path / "model.knotlog-model"
    modelfile.save(trained.model, path)
    loaded = modelfile.load(path)
    labels, _ = classify(loaded, X)
    expected = trained.pipeline.predict(X).tolist()
    assert [loaded.classes[i] for i in labels] == expected
    libsvm = train(db, "vfh", 0.01, EvaluationSettings(solver="libsvm")).model
    assert "solver" not in libsvm.selection  # as every model file before the option
