"""The guard's scorer: a `knotlog train` model's verdict on candidate plans.

Each candidate's features are computed with the model file's own transformer parameters
(`knotlog.analysis.model.episode.transformer`, which refuses a model this knotlog's
transformer cannot reproduce), from the scene cloud and the candidate's commanded
trajectories (`knotlog.guard.plan_samples`). The verdict is the one `knotlog predict`
gives: LIBSVM's one-vs-one vote for the label, and the Platt-calibrated, pairwise-coupled
probability for the attempted primitive (`knotlog.analysis.model.ovo`).

BLAS runs on one thread while the scorer works: a few candidates' features against the
weights is a small product that threads only slow down (measured, bench/guard.py), two
recording workers would each start a thread per core, and a verdict must not depend on
how many threads the machine's BLAS happens to use.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from knotlog.analysis.model import ovo
from knotlog.analysis.model.episode import transformer
from knotlog.analysis.model.modelfile import Model, from_bytes
from knotlog.guard.plan_samples import PlanSampler
from knotlog.recorder.guard import CandidateScorer, Verdict
from knotlog.recorder.trajectory import StepPlan


class ModelScorer:
    """Verdicts of one model on candidate plans."""

    def __init__(self, model: Model, sampler: PlanSampler | None = None) -> None:
        self.model = model
        self.estimator = transformer(model)
        self.sampler = sampler or PlanSampler()
        self.class_index = {name: i for i, name in enumerate(model.classes)}
        self.threads = ThreadpoolController()

    def features(
        self, points_in_world: NDArray[np.float32], plans: Sequence[StepPlan]
    ) -> NDArray[np.float64]:
        """The model's feature vectors of the candidates, one row each."""
        samples = [self.sampler.sample(points_in_world, plan) for plan in plans]
        return np.asarray(self.estimator.transform(samples), np.float64)

    def score(
        self,
        points_in_world: NDArray[np.float32],
        primitive: str,
        plans: Sequence[StepPlan],
    ) -> list[Verdict]:
        model = self.model
        with self.threads.limit(limits=1, user_api="blas"):
            X = self.features(points_in_world, plans)
            values = ovo.decisions(X, model.coef, model.intercept, scale=model.scale)
            winners = ovo.winners(values, len(model.classes))
            probabilities = ovo.probabilities(values, model.platt)[:, self.class_index[primitive]]
        return [
            Verdict(model.classes[int(w)], float(p))
            for w, p in zip(winners, probabilities, strict=True)
        ]


@dataclass(frozen=True)
class ModelScorerFactory:
    """Opens a `ModelScorer` from the model file's bytes, in the process that runs the
    episode: the bytes travel with the episode (to worker processes and Ray nodes), so a
    node need not see the file, and the model is the one whose SHA-256 was recorded."""

    model_bytes: bytes
    name: str  # the file as given, for messages

    def __call__(self) -> CandidateScorer:
        return ModelScorer(from_bytes(self.model_bytes, self.name))
