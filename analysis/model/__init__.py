"""Trained classifiers as safe model files: `knotlog train`, `knotlog predict`, and
`predict_episode_file` for other commands. Importing this package is light."""

from knotlog.analysis.model.api import Prediction, predict, predict_episode_file
from knotlog.analysis.model.errors import ModelFileError, ModelMismatchError

__all__ = ["ModelFileError", "ModelMismatchError", "Prediction", "predict", "predict_episode_file"]
