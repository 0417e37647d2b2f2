"""The command-line scaffolding every layer's commands use: a `Command` (name, help, how
to add its arguments, how to run it, the examples its `--help` ends with), the parser that
reports usage errors as one line and prints a command's notes and examples after its
options, `warn`, and argument types that name the offending value. `knotlog.cli`
registers the commands of `knotlog.recorder.commands` and `knotlog.analysis.commands`.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NoReturn, TypeVar

from knotlog.core.terminal import one_line

PROG = "knotlog"
_N = TypeVar("_N", int, float)


@dataclass(frozen=True)
class Example:
    """A command line that works as written on the default dataset (`logs/default`), and
    what it does, in a few words."""

    line: str  # as typed in a shell: `knotlog NAME ...`
    what: str


@dataclass(frozen=True)
class Command:
    """One subcommand: `knotlog NAME ...`.

    `examples` end its `--help`; `notes`, when given, is more help text put before them,
    made only when the help is shown (it may import what the command's module does not).
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    examples: tuple[Example, ...] = field(default=(), kw_only=True)
    notes: Callable[[], str] | None = field(default=None, kw_only=True)


def examples_text(examples: Sequence[Example]) -> str:
    """The `examples:` section of a `--help`: each example's words as a shell comment, then
    its command line ("" for none)."""
    if not examples:
        return ""
    lines = ["examples:"]
    for example in examples:
        lines += [f"  # {example.what}", f"  {example.line}"]
    return "\n".join(lines)


class KnotlogArgumentParser(argparse.ArgumentParser):
    """Reports a usage error as one line, `knotlog: error: ...`, and exits with status 2;
    its `--help` ends with the notes and the examples it was given, laid out as written."""

    def __init__(
        self,
        *args: Any,
        examples: Sequence[Example] = (),
        notes: Callable[[], str] | None = None,
        **kwargs: Any,
    ) -> None:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)
        self.examples, self.notes = tuple(examples), notes

    def format_help(self) -> str:
        parts = [self.notes() if self.notes is not None else "", examples_text(self.examples)]
        self.epilog = "\n\n".join(p for p in parts if p) or None
        return super().format_help()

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
