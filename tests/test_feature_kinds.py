"""The feature-kind registry (`knotlog.analysis.feature_kinds`) is the one place a kind is
declared: the CLI's choices, the model file's kinds, the evaluation's feature sets and
titles and the parameter hash all come from it, and the hashes are those existing
features rows and model files hold."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from learn_support import synthetic_index
from numpy.typing import NDArray

from knotlog import cli
from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.feature_kinds import KINDS, FeatureKind
from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.constraints import Range, Reals
from knotlog.analysis.features.samples import StepSample
from knotlog.analysis.features.synthetic import synthetic_step
from knotlog.analysis.features.transformers import TrajectoryShapeContext
from knotlog.analysis.model import ModelFileError, modelfile
from knotlog.analysis.model.train import train
from knotlog.core.errors import KnotlogError

# Each kind's default parameters and their hash, as the code before the registry wrote
# them into the features table and model files: what lets those still load and match.
STORED = {
    "tsc": (
        "46855e26a801477c4aae6346f43251e9dd8c8e0412aa2fe2815f62c11859ba81",
        '{"T":10,"density_radius":0.02,"grippers":["left","right"],"n_azimuth":12,'
        '"n_elevation":11,"n_radial":15,"pooling":null,"r_max":1.0,"r_min":0.01}',
    ),
    "vfh": (
        "a3840cb263d6606eac5b6977c49bb5b62079068ce5f68789a1b1a6c941dd2f26",
        '{"grippers":["left","right"],"n_deltas":10,"normal_radius":0.012}',
    ),
    "traj": (
        "ef2308317a69e3f9fae8a128fed64d0b93cc3d4141158d3a6a642a2de311ea15",
        '{"grippers":["left","right"],"n_deltas":10}',
    ),
    "tsc_max": (
        "730ab873fe0285ede9e0c2c3393ff3e39f362a9a52ff62ec6ee7f4e4475c8607",
        '{"T":10,"density_radius":0.02,"grippers":["left","right"],"n_azimuth":12,'
        '"n_elevation":11,"n_radial":15,"pooling":"max","r_max":1.0,"r_min":0.01}',
    ),
}


class PointCount(StepFeatures):
    """A scratch kind: the number of points of the step's cloud, times `scale`."""

    _parameter_ranges: ClassVar[dict[str, Range]] = {"scale": Reals(1e-3, 1e3)}

    def __init__(self, *, scale: float = 1.0) -> None:
        self.scale = scale

    def _validate_params_(self) -> None:
        pass

    def _n_values(self) -> int:
        return 1

    def _feature_names(self) -> list[str]:
        return ["count"]

    def _transform_one(self, sample: StepSample) -> NDArray[np.float64]:
        return np.array([self.scale * len(sample.points_in_world)])


@pytest.fixture
def scratch_kind(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """`count` registered, with `scale=2` as what makes the kind."""
    kind = FeatureKind(
        name="scratch", title="Point count", estimator=f"{__name__}:PointCount", params={"scale": 2}
    )
    monkeypatch.setitem(KINDS, "scratch", kind)
    yield "scratch"


def test_the_four_kinds_come_first_in_the_order_reports_and_the_cli_have_listed_them() -> None:
    assert feature_kinds.names()[: len(STORED)] == tuple(STORED)


@pytest.mark.parametrize("kind", sorted(STORED))
def test_every_kind_gives_the_parameters_and_hash_existing_rows_and_model_files_hold(
    kind: str,
) -> None:
    estimator = feature_kinds.make_estimator(kind, {})
    assert feature_kinds.params_json(estimator) == STORED[kind][1]
    assert feature_kinds.estimator_hash(kind, estimator) == STORED[kind][0]


def test_the_pooled_kind_is_the_shape_context_with_max_pooling_not_a_subclass() -> None:
    estimator = feature_kinds.make_estimator("tsc_max", {})
    assert type(estimator) is TrajectoryShapeContext
    assert estimator.get_params()["pooling"] == "max"
    assert feature_kinds.make_estimator("tsc_max", {"pooling": "mean"}).pooling == "mean"


@pytest.mark.parametrize("kind", feature_kinds.names())
def test_every_kind_names_a_step_features_class_and_a_name_the_options_can_parse(
    kind: str,
) -> None:
    entry = KINDS[kind]
    assert entry.name == kind and not set(kind) & {".", ",", "=", " "}
    assert issubclass(entry.estimator_class(), StepFeatures)
    assert entry.new().get_params(deep=False).items() >= dict(entry.params).items()


def test_a_kind_added_to_the_registry_is_a_choice_of_features_train_and_evaluate(
    scratch_kind: str,
) -> None:
    parser = cli.build_parser()
    every = [*STORED, *(k for k in feature_kinds.names() if k not in STORED)]
    assert every[-1] == scratch_kind
    features = parser.parse_args(["features", "--kind", scratch_kind, "--param", "scratch.scale=3"])
    assert features.kind == [scratch_kind] and features.param == [(scratch_kind, "scale", 3)]
    assert parser.parse_args(["features"]).kind == every
    assert parser.parse_args(["train", "--features", scratch_kind]).features == scratch_kind
    assert parser.parse_args(["evaluate"]).features == every
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command in ("features", "evaluate"):
        usage = " ".join(sub.choices[command].format_help().split())
        assert f"feature sets: {', '.join(every)} (default: all)" in usage


def test_a_kind_added_to_the_registry_is_an_evaluation_feature_set_with_its_title(
    scratch_kind: str,
) -> None:
    assert EvaluationSettings().feature_sets[-1] == scratch_kind
    assert feature_kinds.title(scratch_kind) == "Point count"


def test_a_kind_added_to_the_registry_computes_with_its_parameters(scratch_kind: str) -> None:
    sample = synthetic_step(0, n_points=300)
    estimator = feature_kinds.make_estimators([scratch_kind])[scratch_kind]
    assert estimator.transform([sample]).tolist() == [[2.0 * len(sample.points_in_world)]]
    with pytest.raises(KnotlogError, match=r"^invalid scratch parameters: scale must be"):
        feature_kinds.make_estimators([scratch_kind], {scratch_kind: {"scale": 0}})


def test_a_kind_added_to_the_registry_is_a_kind_model_files_hold(
    scratch_kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    db = tmp_path / "index.duckdb"
    synthetic_index(db, scratch_kind)
    model = train(db, scratch_kind).model
    assert model.params == {"scale": 2} and model.blocks[0].name == scratch_kind
    path = tmp_path / "scratch.knotlog-model"
    modelfile.save(model, path)
    assert modelfile.load(path).kind == scratch_kind
    monkeypatch.delitem(KINDS, scratch_kind)
    with pytest.raises(ModelFileError, match="unknown feature kind 'scratch'"):
        modelfile.load(path)
