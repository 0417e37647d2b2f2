"""The six primitives of two-handed overhand knot tying, in the order they tie it."""

from __future__ import annotations

from knotlog.recorder.primitives.base import Outcome, Plan, Primitive, RopeState, Scene, Variation
from knotlog.recorder.primitives.make_loop import MakeLoop
from knotlog.recorder.primitives.open_loop import OpenLoop
from knotlog.recorder.primitives.pass_through import PassThrough
from knotlog.recorder.primitives.straighten import Straighten
from knotlog.recorder.primitives.tighten import Tighten
from knotlog.recorder.primitives.tuck_under import TuckUnder

SEQUENCE: tuple[Primitive, ...] = (
    Straighten(),
    MakeLoop(),
    OpenLoop(),
    TuckUnder(),
    PassThrough(),
    Tighten(),
)
REGISTRY: dict[str, Primitive] = {p.name: p for p in SEQUENCE}
NAMES: tuple[str, ...] = tuple(REGISTRY)

__all__ = [
    "NAMES",
    "REGISTRY",
    "SEQUENCE",
    "Outcome",
    "Plan",
    "Primitive",
    "RopeState",
    "Scene",
    "Variation",
]
