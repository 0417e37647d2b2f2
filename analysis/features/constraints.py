"""The ranges of the feature transformers' parameters and the memory a parameter set may
ask for, in scikit-learn's `_parameter_constraints` style: each transformer class holds
a small table {parameter: range} (`_parameter_ranges`), and `check_ranges` checks every
parameter against it in one place (`StepFeatures.fit`, before anything is allocated).

Parameters reach the transformers from `knotlog features --param` and from model files,
so a value is checked for its type and its range; then `check_memory` compares the
memory one step's layout and vector will take (`BYTES_PER_VALUE` per value) with
`MAX_STEP_BYTES`. Every refusal is a `ValueError` of one line naming the parameter(s),
the value or the estimate, and the limit.

scikit-learn's own `Interval`/`StrOptions` are not used: they are private API, accept
`True` as an integer, and their messages repeat a value in full however long it is.
Their table is also named `_parameter_ranges`, not `_parameter_constraints`, so that
scikit-learn's checks never mistake it for a table of their constraint objects.
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

# One step of a transformer holds its feature names (about 88 bytes each: measured with
# tracemalloc), its output row and the histograms pooled into it (about 48 bytes).
BYTES_PER_VALUE = 144
# The most one step's layout and vector may take: 1.86 M values (the default TSC has
# 39,600; a training set of 300 steps of that many values is 4.5 GB). A fixed cap, not a
# share of this machine's memory, so a parameter set is valid on any machine.
MAX_STEP_BYTES = 256 << 20

_short = reprlib.Repr()
_short.maxstring, _short.maxother, _short.maxtuple, _short.maxlist = 40, 40, 4, 4


@dataclass(frozen=True)
class Integers:
    """An integer (not a bool) in [low, high]."""

    low: int
    high: int

    def ok(self, value: Any) -> bool:
        is_int = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
        return is_int and self.low <= value <= self.high

    def __str__(self) -> str:
        return f"an integer in [{self.low}, {self.high}]"


@dataclass(frozen=True)
class Reals:
    """A finite number (not a bool) in [low, high]."""

    low: float
    high: float

    def ok(self, value: Any) -> bool:
        is_real = isinstance(value, int | float | np.integer | np.floating)
        return (
            is_real
            and not isinstance(value, bool | np.bool_)
            and math.isfinite(value)
            and self.low <= value <= self.high
        )

    def __str__(self) -> str:
        return f"a number in [{self.low:g}, {self.high:g}]"


@dataclass(frozen=True)
class Choices:
    options: tuple[str | None, ...]

    def ok(self, value: Any) -> bool:
        return (value is None or isinstance(value, str)) and value in self.options

    def __str__(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)


@dataclass(frozen=True)
class Names:
    """A sequence (not a string) of 1 to `max_count` distinct names of 1 to `max_length`
    characters."""

    max_count: int
    max_length: int

    def ok(self, value: Any) -> bool:
        if isinstance(value, str) or not isinstance(value, list | tuple):
            return False
        return (
            1 <= len(value) <= self.max_count
            and all(isinstance(v, str) and 1 <= len(v) <= self.max_length for v in value)
            and len(set(value)) == len(value)
        )

    def __str__(self) -> str:
        return (
            f"a sequence of 1 to {self.max_count} distinct names of "
            f"1 to {self.max_length} characters"
        )


Range = Integers | Reals | Choices | Names


def check_ranges(ranges: Mapping[str, Range], params: Mapping[str, Any]) -> None:
    """A `ValueError` naming the first parameter of `params` outside its range."""
    for name, allowed in ranges.items():
        value = params[name]
        if not allowed.ok(value):
            raise ValueError(f"{name} must be {allowed}, got {_short.repr(value)}")


def _size(n_bytes: float) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes / 1024:.3g} KiB"


def check_memory(n_values: int, sizing: Mapping[str, Any]) -> None:
    """A `ValueError` when one step of `n_values` values (whose number the parameters
    `sizing` make) would take more than `MAX_STEP_BYTES`."""
    estimate = n_values * BYTES_PER_VALUE
    if estimate > MAX_STEP_BYTES:
        given = ", ".join(f"{k}={_short.repr(v)}" for k, v in sizing.items())
        raise ValueError(
            f"{given} make {n_values:,} values per step, about {_size(estimate)} to lay out "
            f"and compute, over the {_size(MAX_STEP_BYTES)} limit"
        )
