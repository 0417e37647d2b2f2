"""The default blueprint sent with every review recording: the 3D scene on the left; the
current step's card above the log of every step on the right; the time panel expanded
on `sim_time`."""

from __future__ import annotations

import rerun.blueprint as rrb

from knotlog.analysis.review.recording import CARD_PATH


def default_blueprint(*, playlist: bool = False) -> rrb.Blueprint:
    """`playlist`: the steps of `--where`, each under `/steps/...`, one after another."""
    scene = rrb.Spatial3DView(
        name="Selected steps" if playlist else "Scene",
        origin="/",
        contents=["+ /**", f"- {CARD_PATH}"],
    )
    side = rrb.Vertical(
        rrb.TextDocumentView(name="Current step", origin=CARD_PATH),
        rrb.TextLogView(name="Steps", origin="/"),
        row_shares=[2, 3],
    )
    return rrb.Blueprint(
        rrb.Horizontal(scene, side, column_shares=[3, 2]),
        rrb.TimePanel(state="expanded", timeline="sim_time"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
