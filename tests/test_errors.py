"""Every `KnotlogError` of the package survives pickling, its message and fields intact:
an error raised in a worker process or a Ray task travels to the driver pickled, and is
reported there as the one line it is in one process."""

from __future__ import annotations

import importlib
import inspect
import pickle
import pkgutil
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import knotlog
from knotlog.core.errors import KnotlogError

# A value of each type a subclass's `__init__` takes: a subclass whose arguments have
# another type fails below until one is added here.
SAMPLES: dict[object, object] = {
    str: "the reason",
    object: 0.25,
    int: 3,
    Path | str: "logs/episode-7.mcap",
    dict[str, int]: {"success": 4, "failure": 1},
}


def subclasses(cls: type[KnotlogError]) -> Iterator[type[KnotlogError]]:
    for sub in cls.__subclasses__():
        yield sub
        yield from subclasses(sub)


def package_errors() -> list[type[KnotlogError]]:
    """KnotlogError and its subclasses in every module of the package (all imported)."""
    for module in pkgutil.walk_packages(knotlog.__path__, "knotlog."):
        if not module.name.endswith(".__main__"):  # that one runs the program
            importlib.import_module(module.name)
    found = [KnotlogError, *subclasses(KnotlogError)]
    return sorted(
        {c for c in found if c.__module__.startswith("knotlog.")}, key=lambda c: c.__qualname__
    )


def an_instance(cls: type[KnotlogError]) -> KnotlogError:
    """`cls` made with a sample of each of its `__init__`'s arguments."""
    if cls.__init__ is Exception.__init__:
        return cls("the message")
    hints = typing.get_type_hints(cls.__init__)
    args: list[Any] = []
    kwargs: dict[str, Any] = {}
    for name, parameter in list(inspect.signature(cls.__init__).parameters.items())[1:]:
        assert hints[name] in SAMPLES, f"{cls.__qualname__}({name}: {hints[name]}): add a sample"
        if parameter.kind is parameter.KEYWORD_ONLY:
            kwargs[name] = SAMPLES[hints[name]]
        else:
            args.append(SAMPLES[hints[name]])
    return cls(*args, **kwargs)


ERRORS = package_errors()


def test_the_package_has_the_errors_that_take_arguments_of_their_own() -> None:
    names = {c.__qualname__ for c in ERRORS}
    assert {"ClassesError", "EpisodeFileError", "InvalidSettingError", "PlanningError"} <= names


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__qualname__)
def test_an_error_comes_back_from_pickle_with_its_message_and_fields(
    cls: type[KnotlogError],
) -> None:
    error = an_instance(cls)
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is cls
    assert str(again) == str(error) and again.args == error.args
    assert vars(again) == vars(error)
