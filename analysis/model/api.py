"""The stable API of `knotlog.analysis.model` for other commands (e.g. `knotlog review`).

`predict_episode_file(model_path, episode_path)` classifies every step of an episode
file with a model file: {step number: Prediction(label, confidence)}. Errors (a damaged
or foreign model file, an unreadable episode file, parameters this knotlog cannot
reproduce) are one-line `KnotlogError`s. Imports are light; the work loads on call.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Prediction:
    label: str  # the predicted label
    confidence: float  # calibrated probability of that label, in (0, 1)


def predict_episode_file(model_path: Path, episode_path: Path) -> dict[int, Prediction]:
    """Each step of the episode file, by step number, classified by the model file."""
    from knotlog.analysis.model.modelfile import load
    from knotlog.analysis.model.prediction import predict_file

    model = load(Path(model_path))
    return {
        p.step: Prediction(p.predicted, p.confidence)
        for p in predict_file(model, Path(episode_path))
    }


def predict(model_file: Path, episode_file: Path) -> list[tuple[int, str, float]]:
    """(step, label, confidence) triples in step order: `predict_episode_file` in the
    shape `knotlog.analysis.review.predictions.from_model` asks for."""
    found = predict_episode_file(model_file, episode_file)
    return [(step, p.label, p.confidence) for step, p in sorted(found.items())]
