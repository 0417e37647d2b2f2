"""Model files made rather than trained: a model of a feature kind with every label the
robot can see and random one-vs-one weights. The guard's cost does not depend on the
weights (bench.guard), and its tests need verdicts that are the guard's, not good ones
(tests/guard_support.py)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from knotlog.analysis import feature_kinds
from knotlog.analysis.model import modelfile
from knotlog.analysis.model.ovo import pairs
from knotlog.recorder.primitives import SEQUENCE
from knotlog.schemas.labels import LABEL_FAILURE

LABELS = tuple(sorted([LABEL_FAILURE, *(p.name for p in SEQUENCE)]))


def synthetic_model(
    kind: str = "traj",
    *,
    classes: tuple[str, ...] = LABELS,
    seed: int = 0,
    params: dict[str, Any] | None = None,
    n_features: int | None = None,
) -> modelfile.Model:
    """A model of `kind` (this knotlog's default parameters unless `params`) with random
    one-vs-one weights; `n_features` other than the transformer's makes a model of other
    features than the guard computes."""
    estimator = feature_kinds.make_estimators([kind])[kind]
    own = json.loads(feature_kinds.params_json(estimator))
    params = {**own, **(params or {})}
    d = n_features if n_features is not None else int(estimator.n_features_out_)
    rng = np.random.default_rng(seed)
    n_pairs = len(pairs(len(classes)))
    return modelfile.Model(
        kind=kind,
        params=params,
        params_hash=feature_kinds.params_hash(kind, params),
        classes=classes,
        blocks=(modelfile.ModelBlock(kind, 0, d),),
        C=1.0,
        scale=np.ones(d),
        coef=rng.normal(0.0, 1.0, size=(n_pairs, d)),
        intercept=rng.normal(0.0, 0.1, size=n_pairs),
        platt=np.tile([-1.0, 0.0], (n_pairs, 1)),
        selection={"method": "fixed"},
        calibration={"method": "fixed"},
        training={"n_steps": 0, "base_seeds": [9]},
        versions={"knotlog": "test"},
    )
