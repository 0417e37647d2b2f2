"""Why a file cannot be indexed."""

from __future__ import annotations


class DamagedFileError(Exception):
    """What makes a file unreadable: `kind` is one of `tables.ERROR_KINDS`."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind, self.message = kind, message
        super().__init__(message)
