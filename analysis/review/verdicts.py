"""The per-step strip, the confidence plot and the guard's plot of a review, all on the
recording's timelines: at each step's start, a point in three rows (top to bottom: the
attempted primitive, the true label, the prediction) coloured by what it says, the
prediction's confidence, coloured right or wrong against the true label, and in a guarded
episode the guard's p(success) of the plan it chose, coloured by whether the step then
succeeded.

Each colour is an entity of its own (`/verdicts/attempted/<primitive>`,
`/verdicts/label/failure`, `/verdicts/prediction/right`, `/confidence/wrong`,
`/guard/failed`, ...) whose
colour, marker and legend name are static (`log_styles`, once per recording); a step adds
one scalar row to the entities it falls in.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import rerun as rr

from knotlog.analysis.review import guarded, palette, texts
from knotlog.analysis.review.columns import Sender
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.labels import LABEL_FAILURE

STRIP_PATH, CONFIDENCE_PATH, GUARD_PATH = "/verdicts", "/confidence", "/guard"
ATTEMPTED_ROW, LABEL_ROW, PREDICTION_ROW = 2.0, 1.0, 0.0  # the strip's rows, as y values
STRIP_MARKER_SIZE, CONFIDENCE_MARKER_SIZE = 6.0, 4.0
Marker = Literal["square", "circle", "cross"]


@dataclass(frozen=True)
class Style:
    """One entity of the strip or the plot: where, and how its points are drawn."""

    path: str
    name: str  # in the plot's legend
    colour: palette.Rgb
    marker: Marker
    size: float


def _attempted(primitive: str) -> Style:
    """Coloured by `log_styles`, which sees every primitive of the recording."""
    path = f"{STRIP_PATH}/attempted/{rr.escape_entity_path_part(primitive)}"
    return Style(path, f"attempted {primitive}", (0, 0, 0), "square", STRIP_MARKER_SIZE)


def _label(step: StepResult) -> Style:
    if step.label == LABEL_FAILURE:
        return Style(f"{STRIP_PATH}/label/failure", "label: failure", palette.FAILURE, "cross", 7.0)
    path = f"{STRIP_PATH}/label/success"
    return Style(path, "label: success", palette.SUCCESS, "square", STRIP_MARKER_SIZE)


def _prediction(step: StepResult, prediction: texts.Prediction) -> tuple[Style, Style]:
    """The prediction's styles in the strip and in the confidence plot."""
    verdict = texts.verdict(step, prediction)
    colour = palette.RIGHT if verdict == "right" else palette.WRONG
    marker: Marker = "circle" if verdict == "right" else "cross"
    return (
        Style(f"{STRIP_PATH}/prediction/{verdict}", f"prediction {verdict}", colour, marker, 6.0),
        Style(
            f"{CONFIDENCE_PATH}/{verdict}",
            f"confidence, {verdict}",
            colour,
            marker,
            CONFIDENCE_MARKER_SIZE,
        ),
    )


def _guard(step: StepResult) -> Style:
    """The guard's probability in its plot: grey circle where the step then succeeded,
    purple cross where it failed (the strip's label colours)."""
    name = f"guard's {guarded.PROBABILITY_NAME}, step"
    if guarded.succeeded(step):
        path = f"{GUARD_PATH}/succeeded"
        return Style(path, f"{name} succeeded", palette.SUCCESS, "circle", CONFIDENCE_MARKER_SIZE)
    return Style(f"{GUARD_PATH}/failed", f"{name} failed", palette.FAILURE, "cross", 5.0)


def _points(
    steps: Sequence[StepResult], key: int, predictions: texts.Predictions | None
) -> Iterable[tuple[Style, int, float]]:
    """(style, index into `steps`, y value) of every point the steps add."""
    for k, step in enumerate(steps):
        yield _attempted(step.attempted), k, ATTEMPTED_ROW
        yield _label(step), k, LABEL_ROW
        prediction = texts.lookup(predictions, key, step.index)
        if prediction is not None:
            strip, plot = _prediction(step, prediction)
            yield strip, k, PREDICTION_ROW
            yield plot, k, prediction.confidence
        guard = guarded.of(step)
        if guard is not None and guarded.plotted(guard):
            yield _guard(step), k, guard.probability


def log_styles(
    rec: rr.RecordingStream,
    steps: Iterable[tuple[int, StepResult]],
    predictions: texts.Predictions | None,
) -> None:
    """The static colour, marker and legend name of every entity the (key, step) pairs
    use, once each."""
    pairs = list(steps)
    colours = palette.primitive_colours(step.attempted for _, step in pairs)
    styles: dict[str, Style] = {}
    for key, step in pairs:
        for drawn, _, _ in _points([step], key, predictions):
            if drawn.path.startswith(f"{STRIP_PATH}/attempted/"):
                drawn = replace(drawn, colour=colours[step.attempted])  # noqa: PLW2901
            styles.setdefault(drawn.path, drawn)
    for style in sorted(styles.values(), key=lambda s: s.path):
        series = rr.SeriesPoints(
            colors=[style.colour],
            markers=[style.marker],
            names=[style.name],
            marker_sizes=[style.size],
        )
        rec.log(style.path, series, static=True)


def log_verdicts(
    steps: Sequence[StepResult],
    *,
    key: int,
    predictions: texts.Predictions | None,
    send: Sender,
) -> None:
    """The steps' points, each at its step's start."""
    by_path: dict[str, list[tuple[int, float]]] = {}
    for style, k, y in _points(steps, key, predictions):
        by_path.setdefault(style.path, []).append((k, y))
    for path, rows in sorted(by_path.items()):
        which = np.array([k for k, _ in rows], np.int64)
        times = np.array([steps[k].start_time_ns for k, _ in rows], np.int64)
        send(path, times, which, rr.Scalars.columns(scalars=[y for _, y in rows]))
