"""What reaches the terminal: text from files and the file system made safe to print,
and standard output whose failed writes can be told from other errors.

A log file's channel names, a query's results, an error message quoting a file, a file's
own name: any of them can hold control characters (an escape sequence recolours, moves
the cursor or retitles a terminal; a newline breaks a one-line message) or, for a name,
bytes that are not UTF-8 (which `os.fsdecode` keeps as lone surrogates, and which
`print` cannot encode). Every such text goes through `printable` before it is shown.

A write to standard output can fail too (`> /dev/full`, a full disk): inside
`guarded_stdout` it raises `OutputError`, which the program reports in one line.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TextIO, TypeVar, cast

_T = TypeVar("_T")

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}
_SURROGATE_ESCAPES = range(0xDC80, 0xDD00)  # os.fsdecode's stand-ins for bytes 0x80-0xff


def printable(value: object) -> str:
    """`value` as text (`str(value)`) with every character that is not printable shown as
    an escape: `\\n`, `\\t`, `\\x1b`, `\\u202e`; a byte of a file name that is not UTF-8
    as `\\xff`. Printable text, spaces included, is unchanged; backslashes are not doubled
    (the result is for reading, not for parsing back)."""
    text = value if isinstance(value, str) else str(value)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else _escape(c) for c in text)


def _escape(char: str) -> str:
    code = ord(char)
    if code in _SURROGATE_ESCAPES:
        return f"\\x{code - 0xDC00:02x}"
    if char in _NAMED:
        return _NAMED[char]
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def located(path: Path) -> str:
    """`path` for a message, printable; a relative one says the folder it is relative to
    (a default such as logs/default means nothing outside the project's folder)."""
    if path.is_absolute():
        return printable(path)
    try:
        here = os.getcwd()
    except OSError:  # the current folder was removed
        return f"{printable(path)} (relative to the current folder)"
    return f"{printable(path)} (relative to the current folder, {printable(here)})"


def flattened(value: object) -> str:
    """`value` (an exception, say) as text on one line: whitespace runs, newlines
    included, become one space. Not escaped: for a message the CLI prints with
    `one_line`."""
    return " ".join(str(value).split())


def one_line(value: object) -> str:
    """`value` as text on one line, safe to print: `flattened`, then `printable`."""
    return printable(flattened(value))


class OutputError(OSError):
    """A write to standard output failed (a closed pipe excepted: that is not an error)."""


class _GuardedStream:
    """A text stream passing everything to `stream`; a failed write or flush raises
    `OutputError` (`BrokenPipeError` passes through as it is). Text the stream cannot
    encode (a file name's stray byte that missed `printable`) is written escaped rather
    than failing the command."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._guarded(self._stream.write, text)
        except UnicodeEncodeError:
            encoding = getattr(self._stream, "encoding", None) or "utf-8"
            escaped = text.encode(encoding, "backslashreplace").decode(encoding)
            return self._guarded(self._stream.write, escaped)

    def writelines(self, lines: Iterable[str]) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        self._guarded(self._stream.flush)

    def _guarded(self, call: Callable[..., _T], *args: Any) -> _T:
        try:
            return call(*args)
        except BrokenPipeError:
            raise
        except OSError as e:
            raise OutputError(e.errno, e.strerror) from e

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextlib.contextmanager
def guarded_stdout() -> Iterator[None]:
    """`sys.stdout` guarded (see `OutputError`) inside the block, restored after it."""
    stream = sys.stdout
    sys.stdout = cast(TextIO, _GuardedStream(stream))
    try:
        yield
    finally:
        sys.stdout = stream
