"""Errors of `knotlog train` and `knotlog predict`; each is reported as one line."""

from __future__ import annotations

from pathlib import Path

from knotlog.core.errors import KnotlogError


class ModelFileError(KnotlogError):
    """A file that is not a knotlog model, or a damaged or unreadable one."""

    def __init__(self, path: Path | str, why: str) -> None:
        self.path, self.why = Path(path), " ".join(why.split())
        super().__init__(f"{path}: {self.why}")


class ModelMismatchError(KnotlogError):
    """A model that does not fit the features it is asked to classify."""
