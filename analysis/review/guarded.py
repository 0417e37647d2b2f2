"""What the guard thought, in review: a guarded episode file (`record --guard MODEL`)
carries in each step result the guard's choice (`GuardChoice`: the candidate that ran, the
model's label for it, its probability of accomplishing the attempted primitive) and in its
`episode` metadata the guard it ran with. Read from the file itself, never from a model;
an unguarded step has none, and shows nothing of it.

The guard's probability is "p(success) of the plan it chose", the probability that the
attempted primitive succeeds, not a confidence in a predicted label (a `--model`'s
`Prediction`), and the texts say so."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass

from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.labels import LABEL_FAILURE

PROBABILITY_NAME = "p(success) of the plan it chose"


@dataclass(frozen=True)
class GuardVerdict:
    """The guard's choice for one step."""

    chosen: int  # the candidate that ran, numbered from 0 (the unguarded robot's plan)
    candidates: int  # K, the candidates drawn
    predicted: str  # the model's label for the plan that ran
    probability: float  # the model's probability that it accomplishes the attempted primitive


def of(step: StepResult) -> GuardVerdict | None:
    """The guard's choice for `step`, or None when the robot ran unguarded."""
    if not step.HasField("guard"):
        return None
    g = step.guard
    return GuardVerdict(g.chosen, len(g.candidate_probabilities), g.predicted, g.probability)


def succeeded(step: StepResult) -> bool:
    """Whether the attempted primitive's post-condition held (the label is then its name)."""
    return step.label != LABEL_FAILURE


def outcome(step: StepResult) -> str:
    return "succeeded" if succeeded(step) else "failed"


def verdict(step: StepResult, guard: GuardVerdict) -> str:
    """The guard's predicted label against the true one: "right" or "wrong"."""
    return "right" if guard.predicted == step.label else "wrong"


def plotted(guard: GuardVerdict | None) -> bool:
    """Whether the step has a probability to plot (a chosen plan's is never NaN, but a
    file is data)."""
    return guard is not None and math.isfinite(guard.probability)


def line(step: StepResult, guard: GuardVerdict) -> str:
    """The guard's part of the step's TextLog entry."""
    return (
        f"; guard ran candidate {guard.chosen} of {guard.candidates}, predicted "
        f"{guard.predicted}, {PROBABILITY_NAME} {guard.probability:.2f}: {verdict(step, guard)}, "
        f"the step {outcome(step)}"
    )


def card_rows(step: StepResult, guard: GuardVerdict) -> list[tuple[str, str]]:
    """The guard's rows of the step's card."""
    mark = "✓ right" if verdict(step, guard) == "right" else "✗ wrong"
    then = "✓ succeeded" if succeeded(step) else "✗ failed"
    return [
        (
            "guard ran",
            f"candidate {guard.chosen} of K = {guard.candidates} (0: the unguarded robot's plan)",
        ),
        ("guard predicted", f"`{guard.predicted}` {mark}"),
        (f"guard: {PROBABILITY_NAME}", f"{guard.probability:.2f} (`{step.attempted}`): {then}"),
    ]


def describe(metadata_json: str | None) -> str:
    """The guard an episode ran with (its `episode` metadata's `guard` key), one line for
    the card; "" for an unguarded file, and for a key that does not parse (the steps'
    choices are still shown)."""
    if not metadata_json:
        return ""
    try:
        guard = json.loads(metadata_json)
        kind, sha = str(guard["model_kind"]), str(guard["model_sha256"])[:12]
        k, threshold = int(guard["candidates"]), guard.get("threshold")
    except (ValueError, KeyError, TypeError):
        return ""
    gives_up = "never gives up" if threshold is None else f"gives up below {float(threshold):.2f}"
    return f"`{kind}` model `{sha}`, K = {k}, {gives_up}"


def summary(steps: Iterable[StepResult]) -> str:
    """The review's summary line's part for the guarded steps; "" when there are none."""
    pairs = [(s, g) for s in steps if (g := of(s)) is not None]
    if not pairs:
        return ""
    right = sum(verdict(s, g) == "right" for s, g in pairs)
    won = sum(succeeded(s) for s, _ in pairs)
    shown = [g.probability for _, g in pairs if plotted(g)]
    mean = f", mean {PROBABILITY_NAME} {sum(shown) / len(shown):.2f}" if shown else ""
    return (
        f"; guard's predictions: {right} right, {len(pairs) - right} wrong; "
        f"{won} of {len(pairs)} guarded steps succeeded{mean}"
    )
