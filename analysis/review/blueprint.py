"""The default blueprint sent with every review recording. On the left, the 3D scene seen
from a set eye, 45 degrees above the table and framed on the workspace where the rope
lies (not on the camera's frustum, a metre up), on a plain light background; under it, on
the time panel's timeline, the per-step strip (attempted, label, prediction) and the
prediction's confidence, and for a guarded episode the guard's p(success) of the plan it
chose. On the right, the current step's card above the log of every
step. The time panel is expanded on `sim_time`."""

from __future__ import annotations

import rerun.blueprint as rrb

from knotlog.analysis.review.recording import CARD_PATH
from knotlog.analysis.review.verdicts import (
    ATTEMPTED_ROW,
    CONFIDENCE_PATH,
    GUARD_PATH,
    PREDICTION_ROW,
    STRIP_PATH,
)

# The eye, in the world frame (z up, the table top at z = 0, the rope laid out around the
# origin within about 0.4 m, a little south of it): south of the table and as high up as
# it is far, looking at the middle of where the rope lies, so the table top fills the view.
EYE_TARGET_M = (0.05, -0.1, 0.0)
EYE_POSITION_M = (0.05, -0.63, 0.53)  # 0.75 m from the target, 45 degrees up
EYE_UP = (0.0, 0.0, 1.0)
SCENE_BACKGROUND = (226, 234, 216)  # plain pale sage: unlike the rope, the cloud and the UI greys


def scene_view(*, playlist: bool = False, guarded: bool = False) -> rrb.Spatial3DView:
    """The 3D view: the world and the grippers, without the card, strip and plots."""
    contents = ["+ /**", f"- {CARD_PATH}", f"- {STRIP_PATH}/**", f"- {CONFIDENCE_PATH}/**"]
    if guarded:
        contents.append(f"- {GUARD_PATH}/**")
    return rrb.Spatial3DView(
        name="Selected steps" if playlist else "Scene",
        origin="/",
        contents=contents,
        background=rrb.Background(kind="SolidColor", color=SCENE_BACKGROUND),
        eye_controls=rrb.EyeControls3D(
            kind="Orbital", position=EYE_POSITION_M, look_target=EYE_TARGET_M, eye_up=EYE_UP
        ),
    )


def default_blueprint(*, playlist: bool = False, guarded: bool = False) -> rrb.Blueprint:
    """`playlist`: the steps of `--where`, each under `/steps/...`, one after another.
    `guarded`: some step was run by the guard, whose plot goes under the confidence's (an
    unguarded recording's blueprint is what it was before the guard)."""
    same_time_axis = rrb.TimeAxis(link="LinkToGlobal")  # the two plots pan and zoom together
    strip = rrb.TimeSeriesView(
        name="Steps: attempted, label, prediction (top to bottom)",
        origin=STRIP_PATH,
        axis_x=same_time_axis,
        axis_y=rrb.ScalarAxis(range=(PREDICTION_ROW - 0.5, ATTEMPTED_ROW + 0.5), zoom_lock=True),
        plot_legend=rrb.PlotLegend("LeftTop", visible=True),
    )
    confidence = rrb.TimeSeriesView(
        name="Confidence of the prediction",
        origin=CONFIDENCE_PATH,
        axis_x=same_time_axis,
        axis_y=rrb.ScalarAxis(range=(0.0, 1.05), zoom_lock=True),
        plot_legend=rrb.PlotLegend("LeftBottom", visible=True),
    )
    scene = scene_view(playlist=playlist, guarded=guarded)
    if guarded:
        guard = rrb.TimeSeriesView(
            name="Guard: p(success) of the plan it chose",
            origin=GUARD_PATH,
            axis_x=same_time_axis,
            axis_y=rrb.ScalarAxis(range=(0.0, 1.05), zoom_lock=True),
            plot_legend=rrb.PlotLegend("LeftBottom", visible=True),
        )
        left = rrb.Vertical(scene, strip, confidence, guard, row_shares=[5, 3, 2, 2])
    else:
        left = rrb.Vertical(scene, strip, confidence, row_shares=[5, 3, 2])
    side = rrb.Vertical(
        rrb.TextDocumentView(name="Current step", origin=CARD_PATH),
        rrb.TextLogView(name="Steps", origin="/"),
        row_shares=[2, 3],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, side, column_shares=[3, 2]),
        rrb.TimePanel(state="expanded", timeline="sim_time"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
