"""How the index names a file: its path relative to the database's folder, with `/`
between folders, as a `path` key of `episodes` and `index_errors`.

A key is UTF-8 text (DuckDB stores nothing else), but a file name is any bytes: a byte
that is not part of UTF-8 is stored as `\\xNN` and a backslash as `\\\\`, so every name
has one key and every key one name (`episode-\\xff.mcap` is the file whose name has
the byte 0xff; a file really named `episode-\\xff.mcap` has the key
`episode-\\\\xff.mcap`). A name that is valid UTF-8 without backslashes is its own key.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

_SURROGATE_ESCAPES = range(0xDC80, 0xDD00)  # os.fsdecode's stand-ins for bytes 0x80-0xff
_ESCAPE = re.compile(r"\\(\\|x[89a-f][0-9a-f])")


def file_key(path: Path, db_dir: Path, *, follow: bool = True) -> str:
    """The key of the file at `path` for an index in `db_dir` (resolved); with `follow`
    (the default) the file's real path is keyed, without it the path of a link itself."""
    where = path.resolve() if follow else path.parent.resolve() / path.name
    text = Path(os.path.relpath(where, db_dir)).as_posix()
    if text.isascii() and "\\" not in text:
        return text
    return "".join(_encode(c) for c in text)


def file_path(key: str, db_dir: Path) -> Path:
    """The file `key` names in an index in `db_dir`: `file_key`'s inverse. Text that is
    not an escape (a key written before keys had them) is taken as it stands."""
    return db_dir / _ESCAPE.sub(_decode, key)


def is_current(key: str, db_dir: Path) -> bool:
    """Whether `key` is what `file_key` gives its own file today (false for a key written
    before backslashes were escaped, which names its file under another key now)."""
    return file_key(file_path(key, db_dir), db_dir, follow=False) == key


def _encode(char: str) -> str:
    if char == "\\":
        return "\\\\"
    if ord(char) in _SURROGATE_ESCAPES:
        return f"\\x{ord(char) - 0xDC00:02x}"
    return char


def _decode(match: re.Match[str]) -> str:
    escape = match.group(1)
    return "\\" if escape == "\\" else chr(0xDC00 + int(escape[1:], 16))
