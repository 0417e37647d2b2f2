"""The error a user can cause or meet: reported by the CLI as one line and exit code 1."""

from __future__ import annotations

from typing import Any


class KnotlogError(Exception):
    """Base of every error knotlog reports to a user as one line.

    It survives pickling, as an error raised in a worker process or a Ray task travels to
    the driver: Exception's own reduce calls the class again with `args` (the message
    alone), which a subclass whose `__init__` takes other arguments refuses; this rebuilds
    the error with its message and attributes instead, without calling `__init__`."""

    def __reduce__(self) -> tuple[Any, ...]:
        return _rebuilt, (type(self), self.args), self.__dict__


def _rebuilt(cls: type[KnotlogError], args: tuple[Any, ...]) -> KnotlogError:
    """`cls`'s error of message `args`; its attributes are the pickle's state."""
    error = Exception.__new__(cls)
    error.args = args
    return error
