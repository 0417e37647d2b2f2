"""One evaluation of a dataset: every section the settings ask for, behind one progress
bar, as an `Evaluation` the report and the `evaluations` table are written from."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from knotlog.analysis.evaluate import controls, curves, nested, out_of_fold, paper
from knotlog.analysis.evaluate.controls import PermutationResult
from knotlog.analysis.evaluate.curves import Curve
from knotlog.analysis.evaluate.failure_detection import FeatureSetDetection, detect
from knotlog.analysis.evaluate.fits import Runner, quiet
from knotlog.analysis.evaluate.nested import NestedResult, PairedTest
from knotlog.analysis.evaluate.out_of_fold import OutOfFold
from knotlog.analysis.evaluate.paper import PaperRow
from knotlog.analysis.evaluate.prepared import prepare
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn.dataset import Dataset
from knotlog.analysis.learn.errors import ClassesError
from knotlog.core.errors import KnotlogError
from knotlog.core.progress import CountProgress, ProgressMode

if TYPE_CHECKING:
    from knotlog.core.cluster import RaySession


@dataclass
class Evaluation:
    settings: EvaluationSettings
    n_steps: int
    n_episodes: int
    dataset_hash: str
    class_counts: dict[str, int]
    feature_params: dict[str, dict[str, Any]]  # feature set -> {params_hash, params, n_features}
    paper: list[PaperRow] = field(default_factory=list)
    nested: dict[str, NestedResult] = field(default_factory=dict)
    paired: list[PairedTest] = field(default_factory=list)
    permutation: dict[str, PermutationResult] = field(default_factory=dict)
    learning: list[Curve] = field(default_factory=list)
    semi_supervised: list[Curve] = field(default_factory=list)
    semi_C: dict[str, float] = field(default_factory=dict)
    solvers: dict[str, str] = field(default_factory=dict)  # section -> solver that fitted it
    seconds: dict[str, float] = field(default_factory=dict)  # per section; not reported
    # The nested cross-validation's per-step predictions, per feature set (the index's
    # `oof_predictions` rows; the report's failure detection is computed from them).
    out_of_fold: dict[str, OutOfFold] = field(default_factory=dict)
    failure_detection: dict[str, FeatureSetDetection] = field(default_factory=dict)


def curve_sets(settings: EvaluationSettings) -> tuple[str, ...]:
    return tuple(n for n in settings.feature_sets if n in settings.curve_sets)


def total_fits(n_steps: int, settings: EvaluationSettings) -> int:
    n_sets = len(settings.feature_sets)
    total = paper.n_fits(n_steps, n_sets) if settings.paper else 0
    if settings.nested:
        total += nested.n_fits(settings, n_sets) + controls.n_fits(settings, n_sets)
        total += curves.n_fits(settings, len(curve_sets(settings)))
    return total


def evaluate(
    dataset: Dataset,
    settings: EvaluationSettings,
    *,
    progress: ProgressMode = "auto",
    ray: RaySession | None = None,
) -> Evaluation:
    """Every section `settings` asks for; the folds fitted by `settings.workers` local
    processes, or as tasks of the Ray session `ray` (the same numbers either way)."""
    counts = dataset.class_counts()
    if len(counts) < 2:
        raise ClassesError(counts)
    if settings.nested and max(counts.values()) < settings.outer_folds:
        largest = max(counts, key=lambda label: counts[label])
        raise KnotlogError(
            f"nested cross-validation's {settings.outer_folds} stratified folds need a label "
            f"with at least {settings.outer_folds} steps; the largest, {largest}, has "
            f"{counts[largest]}: record more steps, or evaluate with --protocol paper"
        )
    y = dataset.labels
    result = Evaluation(
        settings=settings,
        n_steps=dataset.n_steps,
        n_episodes=len(set(dataset.episode_ids.tolist())),
        dataset_hash=dataset.content_hash,
        class_counts=counts,
        feature_params={
            name: {
                "params_hash": m.params_hash,
                "params": m.params,
                "n_features": int(m.values.shape[1]),
            }
            for name, m in dataset.features.items()
        },
    )
    if settings.paper:
        result.solvers["paper_protocol"] = settings.paper_solver()
    if settings.nested:
        result.solvers["nested"] = settings.fit_solver(dataset.n_steps)
    prepared = {
        solver: prepare(dataset, settings.feature_sets, solver)
        for solver in dict.fromkeys(result.solvers.values())
    }
    total = total_fits(dataset.n_steps, settings)
    with quiet(), CountProgress(total, label="evaluate", unit="fits", mode=progress) as bar:
        clock = time.perf_counter()
        run = Runner(bar, settings.workers, ray)

        def lap(section: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            result.seconds[section] = now - clock
            clock = now

        if settings.paper:
            result.paper = paper.run(prepared[result.solvers["paper_protocol"]], y, settings, run)
            lap("paper")
        if settings.nested:
            sets = prepared[result.solvers["nested"]]
            splits = nested.outer_splits(y, settings, settings.outer_repeats)
            for name, data in sets.items():
                folds = nested.run_folds(data, y, splits, settings, run, calibrated=True)
                result.nested[name] = nested.summarise(name, y, splits, folds)
                predictions = [f.predictions for f in folds if f.predictions is not None]
                result.out_of_fold[name] = out_of_fold.collect(
                    name, predictions, dataset, settings.outer_folds
                )
                result.failure_detection[name] = detect(result.out_of_fold[name])
            share = len(splits[0][1]) / len(y)
            if "tsc" in result.nested and "vfh" in result.nested:
                result.paired.append(
                    nested.paired(result.nested["tsc"], result.nested["vfh"], share)
                )
            lap("nested")
            result.permutation = controls.run(sets, y, settings, run)
            lap("permutation")
            for name in curve_sets(settings):
                result.learning.append(curves.learning_curve(sets[name], y, settings, run))
            lap("learning")
            for name in curve_sets(settings):
                C = _most_chosen(result.nested[name].chosen_C, settings.fallback_C)
                result.semi_C[name] = C
                result.semi_supervised += curves.semi_supervised(sets[name], y, C, settings, run)
            lap("semi")
    return result


def _most_chosen(chosen: dict[str, int], fallback: float) -> float:
    if not chosen:
        return fallback
    best = max(chosen.values())
    return min(float(c) for c, n in chosen.items() if n == best)  # ties: the smaller C
