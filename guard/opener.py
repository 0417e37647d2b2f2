"""`--guard MODEL`: the model file read and checked before any episode runs, and the
`GuardSpec` the episodes run with.

A model is refused, in one line naming the file, when it is not a model file, when this
knotlog's transformer does not reproduce its features (`knotlog.analysis.model.episode
.transformer`: another parameter hash or vector length), or when it has no class for a
primitive the robot may attempt (the guard could not score that primitive's candidates).
"""

from __future__ import annotations

import hashlib

from knotlog.analysis.model.archive import read_model_bytes
from knotlog.analysis.model.modelfile import from_bytes
from knotlog.core.errors import KnotlogError
from knotlog.guard.scorer import ModelScorer, ModelScorerFactory
from knotlog.recorder.guard import GuardSpec
from knotlog.recorder.guard_options import GuardRequest
from knotlog.recorder.primitives import SEQUENCE


class GuardModelError(KnotlogError):
    """A model file the guard cannot use."""


def open_guard(request: GuardRequest) -> GuardSpec:
    """The guard `request` asks for, its model checked; a one-line `KnotlogError`."""
    path = request.model
    data = read_model_bytes(path)
    model = from_bytes(data, path)
    missing = [p.name for p in SEQUENCE if p.name not in model.classes]
    if missing:
        raise GuardModelError(
            f"{path}: the model has no class {', '.join(repr(m) for m in missing)}: "
            "the guard cannot score those primitives' candidates; train it on episodes "
            "that attempt every primitive"
        )
    try:
        ModelScorer(model)  # the transformer: refused here, not in the first episode
    except KnotlogError as e:
        raise GuardModelError(f"{path}: {e}") from e
    return GuardSpec(
        open_scorer=ModelScorerFactory(data, str(path)),
        candidates=request.candidates,
        threshold=request.threshold,
        model_sha256=hashlib.sha256(data).hexdigest(),
        model_kind=model.kind,
    )
