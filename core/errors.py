"""The error a user can cause or meet: reported by the CLI as one line and exit code 1."""

from __future__ import annotations


class KnotlogError(Exception):
    """Base of every error knotlog reports to a user as one line."""
