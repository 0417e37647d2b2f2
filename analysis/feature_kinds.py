"""The feature kinds, in one registry: `KINDS` maps each kind's name to its transformer
class and the parameters that make the kind (the rest are the class's defaults).

Everything else is derived from it: the `features --kind`, `train --features` and
`evaluate --features` choices, the kinds a model file may hold, the evaluation's default
feature sets and their titles, and the parameter hash stamped on every features row and
model file. Adding a kind is one entry here (and its class, a `StepFeatures`).

It sits beside `knotlog.analysis.commands`, not in `knotlog.analysis.features` (whose
package imports numpy and scikit-learn), and imports nothing heavy, so the `knotlog`
program builds its parser from it: a kind names its class as `"module:Class"`, imported
when a transformer of the kind is first made.
"""

from __future__ import annotations

import hashlib
import importlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened

if TYPE_CHECKING:
    from knotlog.analysis.features.base import StepFeatures

_TRANSFORMERS = "knotlog.analysis.features.transformers"


@dataclass(frozen=True, kw_only=True)
class FeatureKind:
    """One feature kind: what the `features` table, the CLI and the reports call it.

    Parameters
    ----------
    name
        The kind in the `features` table, the CLI and model files (no `.` or `,`).
    title
        What the evaluation's report calls it.
    estimator
        Its transformer class, a `StepFeatures`, as `"module:Class"`.
    params
        The parameters that make this kind, over the class's defaults: a variant of a
        class is a kind with other parameters, not a subclass.
    """

    name: str
    title: str
    estimator: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def estimator_class(self) -> type[StepFeatures]:
        """The transformer class, imported."""
        module, _, name = self.estimator.partition(":")
        cls: type[StepFeatures] = getattr(importlib.import_module(module), name)
        return cls

    def new(self, **params: Any) -> StepFeatures:
        """A transformer of this kind: its class with the kind's parameters, then `params`,
        unchecked (scikit-learn's `__init__` only stores; `fit` checks)."""
        return self.estimator_class()(**{**self.params, **params})


KINDS: dict[str, FeatureKind] = {
    kind.name: kind
    for kind in (
        FeatureKind(
            name="tsc",
            title="Trajectory Shape Context",
            estimator=f"{_TRANSFORMERS}:TrajectoryShapeContext",
        ),
        FeatureKind(name="vfh", title="VFH", estimator=f"{_TRANSFORMERS}:VFHBaseline"),
        FeatureKind(
            name="traj", title="Trajectory only", estimator=f"{_TRANSFORMERS}:TrajectoryOnly"
        ),
        FeatureKind(  # the pooling ablation
            name="tsc_max",
            title="TSC, max-pooled",
            estimator=f"{_TRANSFORMERS}:TrajectoryShapeContext",
            params={"pooling": "max"},
        ),
    )
}


def names() -> tuple[str, ...]:
    """Every kind's name, in the registry's order (read when called, not at import)."""
    return tuple(KINDS)


def title(name: str) -> str:
    """The report's name for a kind; the name itself for one not registered."""
    kind = KINDS.get(name)
    return kind.title if kind else name


def params_json(estimator: StepFeatures) -> str:
    """A transformer's `get_params()` as compact JSON with sorted keys: the `params` the
    features table and model files record."""
    return json.dumps(estimator.get_params(deep=False), sort_keys=True, separators=(",", ":"))


def params_hash(kind: str, params: Mapping[str, Any]) -> str:
    """The parameter hash of a kind and its parameters as `params_json` gives them back:
    the SHA-256 of `{"kind": ..., "params": ...}` as JSON with sorted keys."""
    text = json.dumps({"kind": kind, "params": params}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def estimator_hash(kind: str, estimator: StepFeatures) -> str:
    """`params_hash` of a transformer of `kind`."""
    return params_hash(kind, json.loads(params_json(estimator)))


def make_estimator(kind: str, params: Mapping[str, Any]) -> StepFeatures:
    """A transformer of `kind` with `params` (as `get_params()` JSON gives them), its
    parameters checked (`StepFeatures.check_params`) but not fitted; a one-line
    `ValueError` naming what is wrong."""
    estimator = KINDS[kind].new()
    given = dict(params)
    if isinstance(given.get("grippers"), list):  # JSON has no tuples
        given["grippers"] = tuple(given["grippers"])
    estimator.set_params(**given)  # a ValueError for a name the transformer has not
    estimator.check_params()
    return estimator


def make_estimators(
    kinds: Sequence[str], overrides: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, StepFeatures]:
    """A fitted transformer per kind, with `overrides[kind]` as its parameters; a
    one-line `KnotlogError` for parameters the transformer refuses."""
    out: dict[str, StepFeatures] = {}
    for kind in kinds:
        try:
            estimator = make_estimator(kind, (overrides or {}).get(kind, {}))
            estimator.fit([])
        except ValueError as e:
            raise KnotlogError(f"invalid {kind} parameters: {flattened(e)}") from e
        out[kind] = estimator
    return out
