"""The episode files of a run, and what indexing one of them comes to (`process`), done
in the main process or in a worker: read it, hash it, decide whether it changed, scan it.

`process` is a plain function of picklable values, so `multiprocessing` can run it.
"""

from __future__ import annotations

import errno
import hashlib
import os
import stat
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from knotlog.analysis.index.rows import EpisodeParts
from knotlog.analysis.index.scan import FileIdentity, scan_parts
from knotlog.analysis.index.store import Known
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import printable
from knotlog.schemas import topics
from knotlog.schemas.mcapio.damage import DamagedFileError


@dataclass(frozen=True)
class Found:
    files: list[Path]  # the episode files, sorted, each once
    links: list[tuple[Path, str]]  # links not followed, sorted: the link, why


def episode_files(roots: Iterable[Path]) -> Found:
    """The `.mcap` files under these folders (or these files), and the symbolic links
    under the folders that were not followed: dangling ones, loops, and links to folders
    (never entered, so a link cannot lead the walk out of the folder or round in a
    circle). `.mcap.partial` files (recordings in progress) are not episode files."""
    found: dict[Path, Path] = {}
    links: dict[Path, tuple[Path, str]] = {}
    for root in roots:
        if root.is_file():
            found.setdefault(root.resolve(), root)
        elif root.is_dir():
            for folder, folders, names in os.walk(root):  # lists links to folders, enters none
                for name in (*folders, *names):
                    path = Path(folder, name)
                    why = skipped_link(path)
                    if why is not None:
                        links.setdefault(path.parent.resolve() / name, (path, why))
                    elif name.endswith(topics.FILE_SUFFIX) and path.is_file():
                        found.setdefault(path.resolve(), path)
        else:
            raise KnotlogError(f"no such folder or file: {printable(root)}")
    return Found(sorted(found.values()), sorted(links.values()))


def skipped_link(path: Path) -> str | None:
    """Why the walk does not follow `path`, a symbolic link; None when it is no link, or
    a link to something else than a folder (a file, followed when it is an episode's)."""
    try:
        target = printable(os.readlink(path))
    except OSError:  # not a link (any more)
        return None
    try:
        is_folder = stat.S_ISDIR(path.stat().st_mode)
    except OSError as e:
        if e.errno == errno.ELOOP:
            return f"symbolic link loop (-> {target})"
        if e.errno == errno.ENOENT:
            return f"dangling symbolic link (-> {target})"
        return f"symbolic link that cannot be followed (-> {target}): {e.strerror or e}"
    if not is_folder:
        return None
    if path.parent.resolve().is_relative_to(path.resolve()):
        return f"symbolic link to a folder it is in (a loop; -> {target}), not followed"
    return f"symbolic link to a folder (-> {target}), not followed; index that folder itself"


@dataclass(frozen=True)
class Task:
    path: Path
    key: str  # the path as the index stores it
    old: Known | None  # what the index holds for it
    episode_id: int  # its id if it gets episode rows
    clouds: bool


@dataclass(frozen=True)
class Outcome:
    task: Task
    size_bytes: int
    mtime_ns: int
    content_hash: str | None
    rows: EpisodeParts | None = None  # indexed
    error: DamagedFileError | None = None  # could not be indexed
    # neither: unchanged (skipped)

    @property
    def skipped(self) -> bool:
        return self.rows is None and self.error is None


def unchanged(old: Known | None, size: int, digest: str, clouds: bool) -> bool:
    """The index already holds this content, and what was asked of it (`--clouds`)."""
    if old is None or (old.size_bytes, old.content_hash) != (size, digest):
        return False
    return old.episode_id is None or old.clouds or not clouds


_buffers = threading.local()  # a thread's file buffer, reused from file to file


def read(path: Path) -> tuple[memoryview, int]:
    """The content of the file and its modification time (ns), in one open and one read
    for most files, into this thread's buffer (reading into memory already mapped saves
    faulting in fresh pages every file): the content stays valid until the thread's next
    `read`."""
    with open(path, "rb", buffering=0) as f:
        stat = os.fstat(f.fileno())
        buffer: bytearray | None = getattr(_buffers, "data", None)
        if buffer is None or len(buffer) <= stat.st_size:
            buffer = _buffers.data = bytearray(stat.st_size + (1 << 16))
        size = 0
        while True:  # to the end, should the file have grown since
            got = f.readinto(memoryview(buffer)[size:])
            if not got:
                break
            size += got
            if size == len(buffer):
                buffer = _buffers.data = buffer + bytearray(len(buffer))
    return memoryview(buffer)[:size], stat.st_mtime_ns


def process(task: Task) -> Outcome:
    """Index one file: its rows (which hold nothing of the file's buffer), or why not."""
    try:
        data, mtime_ns = read(task.path)
    except OSError as e:
        why = DamagedFileError("unreadable", f"cannot read: {e.strerror or e}")
        return Outcome(task, 0, 0, None, error=why)
    digest = hashlib.sha256(data).hexdigest()
    if unchanged(task.old, len(data), digest, task.clouds):
        return Outcome(task, len(data), mtime_ns, digest)
    identity = FileIdentity(task.key, len(data), mtime_ns, digest)
    try:
        rows = scan_parts(data, identity, task.episode_id, clouds=task.clouds)
    except DamagedFileError as e:
        return Outcome(task, len(data), mtime_ns, digest, error=e)
    return Outcome(task, len(data), mtime_ns, digest, rows=rows)
