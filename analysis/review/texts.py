"""What a step says in review: one TextLog line and a Markdown card, with the prediction
for it (when there is one) marked right or wrong against the true label, and in a guarded
episode the guard's verdict on the plan that ran (`guarded`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from knotlog.analysis.review import guarded
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.labels import LABEL_FAILURE


@dataclass(frozen=True)
class Prediction:
    label: str
    confidence: float
    source: str = ""  # "out-of-fold" for `knotlog evaluate`'s; "" for a model's own


# (episode key, step index) -> prediction. The key is the index's episode_id when the
# steps come from an index (`--db`), else the episode's seed.
Predictions = Mapping[tuple[int, int], Prediction]


def _crossings(text: str) -> str:
    return text or "-"


def verdict(step: StepResult, prediction: Prediction) -> str:
    return "right" if prediction.label == step.label else "wrong"


def line(key: int, step: StepResult, prediction: Prediction | None) -> str:
    """The step's TextLog entry: attempted primitive, true label, reason, crossings before
    and after, the prediction, right or wrong, and the guard's verdict."""
    text = (
        f"episode {key} step {step.index}: attempted {step.attempted}, label {step.label}, "
        f"reason {step.reason or '-'}, crossings {_crossings(step.crossings_before)} -> "
        f"{_crossings(step.crossings_after)}"
    )
    if prediction is not None:
        text += (
            f"; predicted {prediction.label} (confidence {prediction.confidence:.2f}): "
            f"{verdict(step, prediction)}"
        )
    guard = guarded.of(step)
    if guard is not None:
        text += guarded.line(step, guard)
    return text


def level(step: StepResult, prediction: Prediction | None) -> str:
    """TextLog level: WARN for a failed step or a wrong prediction (the guard's too), else
    INFO."""
    wrong = prediction is not None and prediction.label != step.label
    guard = guarded.of(step)
    wrong |= guard is not None and guarded.verdict(step, guard) == "wrong"
    return "WARN" if step.label == LABEL_FAILURE or wrong else "INFO"


def card(
    key: int, seed: int, step: StepResult, prediction: Prediction | None, *, guard_model: str = ""
) -> str:
    """The step as a Markdown table, for the TextDocument shown while it plays.
    `guard_model`: the guard a guarded episode ran with (`guarded.describe`)."""
    rows = [
        ("attempted", f"`{step.attempted}`"),
        ("label", f"**{step.label}**"),
        ("reason", step.reason or "-"),
        (
            "crossings",
            f"`{_crossings(step.crossings_before)}` → `{_crossings(step.crossings_after)}`",
        ),
        ("overhand after", "yes" if step.overhand else "no"),
        ("time", f"{step.start_time_ns * 1e-9:.3f} s – {step.end_time_ns * 1e-9:.3f} s"),
    ]
    if prediction is not None:
        mark = "✓ right" if verdict(step, prediction) == "right" else "✗ wrong"
        name = f"predicted ({prediction.source})" if prediction.source else "predicted"
        rows.append((name, f"`{prediction.label}` ({prediction.confidence:.2f}) {mark}"))
    guard = guarded.of(step)
    if guard is not None:
        if guard_model:
            rows.append(("guard", guard_model))
        rows += guarded.card_rows(step, guard)
    table = "\n".join(f"| {name} | {value} |" for name, value in rows)
    return f"### Episode {key} (seed {seed}), step {step.index}\n\n| | |\n|---|---|\n{table}\n"


def lookup(predictions: Predictions | None, key: int, step: int) -> Prediction | None:
    return None if predictions is None else predictions.get((key, step))


def counts(
    predictions: Mapping[tuple[int, int], Prediction], steps: Mapping[tuple[int, int], str]
) -> tuple[int, int]:
    """(right, wrong) among the steps (key -> true label) that have a prediction."""
    right = sum(
        1 for k, label in steps.items() if k in predictions and predictions[k].label == label
    )
    wrong = sum(
        1 for k, label in steps.items() if k in predictions and predictions[k].label != label
    )
    return right, wrong
