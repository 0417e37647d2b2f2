"""Output files written under a temporary name in their own folder and renamed when
complete, so a file under its final name is never half-written: a full disk, a failed
write or a crash leaves the previous file (or none) there, never a truncated one.

`writing` is the general form (the writer, a library or DuckDB fills the temporary
file); `write_bytes` and `write_text` are the common cases. The episode writer names its
temporary file itself (a `.partial` that `--resume` finds) and only shares `publish`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import printable

TEMPORARY_SUFFIX = ".tmp"
_NAME_KEPT = 100  # characters of the final name in the temporary one


def cannot_write(path: Path, error: BaseException) -> KnotlogError:
    """The one-line error of a failed write of `path`."""
    why = error.strerror if isinstance(error, OSError) and error.strerror else error
    return KnotlogError(f"cannot write {printable(path)}: {' '.join(str(why).split())}")


def temporary_name(path: Path, *, made: bool = True) -> Path:
    """A new, empty file next to `path` (`.<name>.<random>.tmp`, the name escaped as
    `printable` does and cut at 100 characters), with the permissions an
    ordinary new file gets (not `mkstemp`'s 0600); its folder is made if missing. Without
    `made`, only the name, free (for a writer that refuses an existing file)."""
    try:
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory")
        path.parent.mkdir(parents=True, exist_ok=True)
        # The name, printable and cut short: a library that cannot take the odd bytes of
        # a name (rerun, DuckDB) can still write the temporary file, and the rename
        # stays within the file system's name length.
        prefix = f".{printable(path.name)[:_NAME_KEPT]}."
        fd, name = tempfile.mkstemp(prefix=prefix, suffix=TEMPORARY_SUFFIX, dir=path.parent)
        umask = os.umask(0)
        os.umask(umask)
        try:
            os.fchmod(fd, 0o666 & ~umask)
        finally:
            os.close(fd)
        if not made:
            os.unlink(name)
    except OSError as e:
        raise cannot_write(path, e) from e
    return Path(name)


def publish(temporary: Path, path: Path, *, fsync: bool = True) -> None:
    """Rename the complete `temporary` to `path` (atomically, replacing what was there);
    with `fsync`, the file's data and then the rename are on disk when this returns."""
    if fsync:
        fd = os.open(temporary, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    os.replace(temporary, path)
    if fsync:
        fsync_directory(path.parent)


def fsync_directory(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def writing(
    path: Path, *, made: bool = True, companions: Sequence[str] = (), fsync: bool = True
) -> Iterator[Path]:
    """`with writing(path) as temporary: <fill temporary>`: the temporary file (see
    `temporary_name`) is renamed to `path` when the block ends normally; when it raises
    (or the rename fails) the temporary file, and any `<temporary><suffix>` of
    `companions` (a database's `.wal`), is removed. An `OSError` becomes a one-line
    `KnotlogError` naming `path`."""
    temporary = temporary_name(path, made=made)
    try:
        yield temporary
        publish(temporary, path, fsync=fsync)
    except BaseException as e:
        for leftover in (temporary, *(Path(f"{temporary}{s}") for s in companions)):
            with contextlib.suppress(OSError):
                leftover.unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise cannot_write(path, e) from e
        raise


def write_bytes(path: Path, data: bytes) -> None:
    """`data` to `path` through a temporary file; one line when that fails."""
    with writing(path) as temporary:
        temporary.write_bytes(data)


def write_text(path: Path, text: str) -> None:
    """`text` (UTF-8) to `path` through a temporary file; one line when that fails."""
    write_bytes(path, text.encode())
