"""The command-line scaffolding every layer's commands use: a `Command` (name, help, how
to add its arguments, how to run it), the parser that reports usage errors as one line,
`warn`, and argument types that name the offending value. `knotlog.cli` registers the
commands of `knotlog.recorder.commands` and `knotlog.analysis.commands`.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import NoReturn, TypeVar

from knotlog.core.terminal import one_line

PROG = "knotlog"
_N = TypeVar("_N", int, float)


@dataclass(frozen=True)
class Command:
    """One subcommand: `knotlog NAME ...`."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


class KnotlogArgumentParser(argparse.ArgumentParser):
    """Reports a usage error as one line, `knotlog: error: ...`, and exits with status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{PROG}: error: {one_line(message)}\n")


def warn(line: str) -> None:
    """`knotlog: warning: <line>` on stderr, on one line and safe to print."""
    print(f"{PROG}: warning: {one_line(line)}", file=sys.stderr, flush=True)


# -- argument types: each names the offending value in its message --------------------


def _checked(
    kind: Callable[[str], _N], ok: Callable[[_N], bool], expected: str
) -> Callable[[str], _N]:
    def parse(text: str) -> _N:
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


positive_int = _checked(int, lambda v: v > 0, "a positive integer")
non_negative_int = _checked(int, lambda v: v >= 0, "an integer >= 0")
unit_float = _checked(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]")
non_negative_float = _checked(float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")
port_number = _checked(int, lambda v: 1 <= v <= 65535, "a port number in 1..65535")


def ip_address(text: str) -> str:
    """An IPv4 or IPv6 address (`--bind`), in its normal form."""
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an IP address such as 127.0.0.1, got {text!r}"
        ) from None


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argument type: an integer in [low, high]."""
    return _checked(int, lambda v: low <= v <= high, f"an integer in [{low}, {high}]")


def float_in(low: float, high: float) -> Callable[[str], float]:
    """An argument type: a finite number in [low, high]."""
    return _checked(
        float, lambda v: math.isfinite(v) and low <= v <= high, f"a number in [{low:g}, {high:g}]"
    )
