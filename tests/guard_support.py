"""Model files for the guard's tests, made here rather than trained: a model with every
label the robot can see and random weights (`bench.synthetic_models`: what matters is
that its verdicts are the guard's, not that they are good), and variants the guard must
refuse."""

from __future__ import annotations

from pathlib import Path

from bench.synthetic_models import LABELS, synthetic_model
from knotlog.analysis.model import modelfile

__all__ = ["LABELS", "save_model", "synthetic_model"]


def save_model(model: modelfile.Model, path: Path) -> Path:
    path.write_bytes(modelfile.to_bytes(model))
    return path
