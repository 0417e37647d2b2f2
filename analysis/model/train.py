"""`knotlog train`: fit the paper's SVM (`knotlog.analysis.learn.svm.make_svm`) on every indexed
step and describe it as a `Model`. With the scalable solver (`--solver liblinear`, or auto
on a large dataset) LIBLINEAR's one-vs-one (`knotlog.analysis.learn.linear`) instead, on
the features as computed, everywhere below; its model file is the same format, with the
solver and its parameters in `selection`.

C is given, or chosen by the evaluation's stratified k-fold grid search
(`knotlog.analysis.evaluate.nested.grid_search`, its C grid and seed) on span coordinates, which
keep every dot product and so every fit (`knotlog.analysis.learn.span`). The final model is then
fitted on the raw features, so that its one-vs-one weights are in feature space and a
model applies to any step's vector. The confidence's sigmoids are fitted on out-of-fold
decision values of the chosen C (stratified k-fold again, on span coordinates).
"""

from __future__ import annotations

import hashlib
import json
import platform
from dataclasses import asdict, dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.pipeline import Pipeline

from knotlog.analysis.evaluate.fits import quiet
from knotlog.analysis.evaluate.nested import grid_search, inner_folds
from knotlog.analysis.evaluate.prepared import Prepared, prepare
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn import dataset
from knotlog.analysis.learn.errors import ClassesError
from knotlog.analysis.learn.matrices import dense
from knotlog.analysis.learn.solvers import LIBLINEAR
from knotlog.analysis.model import ovo
from knotlog.analysis.model.calibration import Fit, fit_pairs, platt_sigmoids
from knotlog.analysis.model.modelfile import Model, ModelBlock
from knotlog.core.errors import KnotlogError


@dataclass(frozen=True)
class Trained:
    model: Model
    n_episodes: int
    training_accuracy: float  # on the training steps themselves: optimistic
    pipeline: Pipeline  # the fitted `make_svm` pipeline the model was read from
    notes: tuple[str, ...]


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name, package in (
        ("knotlog", "knotlog"),
        ("numpy", "numpy"),
        ("scikit-learn", "scikit-learn"),
        ("scipy", "scipy"),
        ("duckdb", "duckdb"),
    ):
        try:
            out[name] = version(package)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


def training_set_hash(data: dataset.Dataset, kind: str) -> str:
    """sha256 of what the model was fitted on: the episode files (the dataset's content
    hash), each row's episode, step and label, and the features' parameter hash."""
    text = json.dumps(
        {
            "content_hash": data.content_hash,
            "episode_ids": data.episode_ids.tolist(),
            "steps": data.steps.tolist(),
            "labels": data.labels.tolist(),
            "features": {kind: data.features[kind].params_hash},
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def choose_c(
    data: Prepared, y: NDArray[np.str_], settings: EvaluationSettings
) -> tuple[float, dict[str, Any]]:
    folds = inner_folds(y, settings)
    if folds < 2:
        raise KnotlogError(
            f"choosing C by cross-validation needs a class of at least 2 steps; "
            f"the dataset has {len(y)} steps; give --C VALUE"
        )
    search = grid_search(data, settings, y)  # `folds` folds, as computed above
    with quiet():
        search.fit(data.X, y)
    C = float(search.best_params_["svm__C"])
    scores = [float(s) for s in search.cv_results_["mean_test_score"]]
    return C, {
        "method": "cross-validation",
        "folds": folds,
        "stratified": True,
        "shuffle_seed": settings.seed,
        "scoring": "accuracy",
        "grid": [float(c) for c in settings.C_grid],
        "mean_accuracy": scores,
        "ties": "smallest C",
        "search_space": "the features as computed"
        if data.solver == LIBLINEAR
        else "span coordinates (same dot products as the raw features)",
    }


def _training_record(db_path: Path, data: dataset.Dataset, kind: str) -> dict[str, Any]:
    """What a model file says of the steps it was trained on."""
    return {
        "db": str(db_path),
        "n_steps": data.n_steps,
        "n_episodes": len(set(data.episode_ids.tolist())),
        "class_counts": data.class_counts(),
        "dataset_content_hash": data.content_hash,
        "training_set_hash": training_set_hash(data, kind),
        "base_seeds": _base_seeds(db_path, data),
    }


def _base_seeds(db_path: Path, data: dataset.Dataset) -> list[int]:
    """The base seeds of the training episodes: `guard-study` refuses to test a model on
    episodes of a base seed it was trained on."""
    con = dataset.connect_read_only(db_path)
    try:
        ids = sorted(set(data.episode_ids.tolist()))
        rows = con.execute(
            "SELECT DISTINCT base_seed FROM episodes WHERE list_contains(?, episode_id) "
            "ORDER BY base_seed",
            [ids],
        ).fetchall()
    finally:
        con.close()
    return [int(b) for (b,) in rows]


def train(
    db_path: Path,
    kind: str,
    C: float | None = None,
    settings: EvaluationSettings | None = None,
) -> Trained:
    """The model of the index's steps with the `kind` features; `C` None: chosen by
    cross-validation."""
    settings = settings or EvaluationSettings()
    data = dataset.load(db_path, [kind])
    counts = data.class_counts()
    if len(counts) < 2:
        raise ClassesError(counts)
    matrix = data.features[kind]
    y = data.labels
    classes = tuple(sorted(counts))
    prepared = prepare(data, (kind,), settings.fit_solver(data.n_steps))[kind]
    notes = []
    small = [c for c, n in counts.items() if n < settings.inner_folds]
    if small:
        notes.append(
            f"fewer steps than the {settings.inner_folds} folds: "
            + ", ".join(f"{c} {counts[c]}" for c in small)
        )
    if C is None:
        C, selection = choose_c(prepared, y, settings)
    else:
        selection = {"method": "given"}
    if prepared.solver == LIBLINEAR:  # a LIBSVM model's file says nothing of its solver
        selection |= {"solver": LIBLINEAR, "liblinear": asdict(settings.liblinear)}
    X = prepared.X if prepared.solver == LIBLINEAR else dense(matrix.values)
    how = Fit(prepared.solver, matrix.blocks, settings.liblinear)
    pipe, coef, intercept = fit_pairs(C, how, X, y)
    fitted_classes = pipe["svm"].classes_
    if tuple(str(c) for c in fitted_classes) != classes:
        raise KnotlogError(f"the SVM's classes {list(fitted_classes)} are not {list(classes)}")
    yi = ovo.class_index(classes, y.tolist())
    folds = inner_folds(y, settings)
    platt, per_pair = platt_sigmoids(
        prepared, yi, len(classes), C, folds=folds, seed=settings.seed, linear=settings.liblinear
    )
    if min(per_pair) == 0:
        notes.append("some class pairs have no out-of-fold decision values: confidence 0.5 there")
    scale = np.asarray(pipe["scale"].scale_, np.float64)
    fitted = ovo.winners(ovo.decisions(matrix.values, coef, intercept, scale=scale), len(classes))
    model = Model(
        kind=kind,
        params=matrix.params,
        params_hash=matrix.params_hash,
        classes=classes,
        blocks=tuple(ModelBlock(b.name, b.start, b.stop) for b in matrix.blocks),
        C=float(C),
        scale=scale,
        coef=coef,
        intercept=intercept,
        platt=platt,
        selection=selection,
        calibration={
            "method": "platt",
            "fitted_on": "out-of-fold decision values of the chosen C",
            "folds": folds if folds >= 2 else 0,
            "shuffle_seed": settings.seed,
            "samples_per_pair": per_pair,
            "coupling": "Wu, Lin and Weng 2004 (LIBSVM multiclass_probability)",
        },
        training=_training_record(db_path, data, kind),
        versions=versions(),
    )
    return Trained(
        model=model,
        n_episodes=len(set(data.episode_ids.tolist())),
        training_accuracy=float(np.mean(fitted == yi)),
        pipeline=pipe,
        notes=tuple(notes),
    )
