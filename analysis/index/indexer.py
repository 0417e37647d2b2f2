"""`knotlog index`: bring the index up to date with the episode files under some folders.

Incremental: a file whose size and content hash match what the index holds is skipped
(a new modification time alone is recorded, nothing is re-read into the tables); any
other file is (re-)indexed; the rows of files that no longer exist are removed. So a
second run over the same files leaves every table as it was.

A damaged file never stops the run: it gets an `index_errors` row, with its kind and a
one-line reason, and a warning on stderr; a file cut short is indexed up to its last
complete chunk and marked `recovered`.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from analysis.index import store
from analysis.index.mcapfile import McapDamage
from analysis.index.progress import FileProgress
from analysis.index.scan import FileIdentity, scan
from recorder.exceptions import KnotlogError
from recorder.log import topics
from recorder.progress import ProgressMode

DB_NAME = "index.duckdb"
BATCH_FILES, BATCH_ROWS = 256, 400_000  # a transaction's size, bounding memory


@dataclass
class IndexReport:
    files: int = 0
    indexed: int = 0
    recovered: int = 0  # of `indexed`
    skipped: int = 0
    removed: int = 0
    errors: list[tuple[str, str, str]] = field(default_factory=list)  # new: path, kind, why
    unchanged_errors: int = 0  # files known to be damaged, unchanged since
    bytes_read: int = 0
    seconds: float = 0.0


def episode_files(roots: Iterable[Path]) -> list[Path]:
    """The `.mcap` files under these folders (or these files), sorted, each once.
    `.mcap.partial` files (recordings in progress) are not episode files."""
    found: dict[Path, Path] = {}
    for root in roots:
        if root.is_file():
            found.setdefault(root.resolve(), root)
        elif root.is_dir():
            for path in sorted(root.rglob(f"*{topics.FILE_SUFFIX}")):
                if path.is_file():
                    found.setdefault(path.resolve(), path)
        else:
            raise KnotlogError(f"no such folder or file: {root}")
    return sorted(found.values())


def index(
    roots: Sequence[Path],
    db_path: Path,
    *,
    clouds: bool = False,
    progress: ProgressMode = "never",
    warn: Callable[[str], None] = lambda line: None,
) -> IndexReport:
    started = time.perf_counter()
    report = IndexReport()
    files = episode_files(roots)
    report.files = len(files)
    con = store.open_for_writing(db_path)
    try:
        known = store.known_files(con)
        next_id = store.next_episode_id(con)
        db_dir = db_path.resolve().parent
        seen: set[str] = set()
        batch = store.Batch()
        with FileProgress(len(files), mode=progress) as bar:
            for path in files:
                key = Path(os.path.relpath(path.resolve(), db_dir)).as_posix()
                seen.add(key)
                old = known.get(key)
                episode_id = old.episode_id if old and old.episode_id is not None else next_id
                next_id += episode_id == next_id
                _one_file(path, key, old, episode_id, clouds, batch, report, warn)
                if len(batch) >= BATCH_FILES or batch.n_rows >= BATCH_ROWS:
                    store.write(con, batch)
                    batch = store.Batch()
                bar.advance()
        store.write(con, batch)
        gone = [k for k in known if k not in seen and not (db_dir / k).exists()]
        store.remove(
            con,
            [i for k in gone if (i := known[k].episode_id) is not None],
            [k for k in gone if known[k].episode_id is None],
        )
        report.removed = len(gone)
    finally:
        con.close()
    report.seconds = time.perf_counter() - started
    return report


def _one_file(
    path: Path,
    key: str,
    old: store.Known | None,
    episode_id: int,
    clouds: bool,
    batch: store.Batch,
    report: IndexReport,
    warn: Callable[[str], None],
) -> None:
    try:
        mtime_ns = path.stat().st_mtime_ns
        data = path.read_bytes()
    except OSError as e:
        _failed(key, "unreadable", f"cannot read: {e.strerror or e}", (0, 0, None), old, batch)
        report.errors.append((key, "unreadable", f"cannot read: {e.strerror or e}"))
        warn(f"{path}: cannot read: {e.strerror or e}")
        return
    report.bytes_read += len(data)
    digest = hashlib.sha256(data).hexdigest()
    if old is not None and (old.size_bytes, old.content_hash) == (len(data), digest):
        if old.episode_id is None or old.clouds or not clouds:
            if old.mtime_ns != mtime_ns:
                batch.mtimes.append((key, mtime_ns))
            if old.episode_id is None:
                report.unchanged_errors += 1
            else:
                report.skipped += 1
            return
    identity = FileIdentity(key, len(data), mtime_ns, digest)
    try:
        rows = scan(data, identity, episode_id, clouds=clouds)
    except McapDamage as e:
        _failed(key, e.kind, e.message, (len(data), mtime_ns, digest), old, batch)
        report.errors.append((key, e.kind, e.message))
        warn(f"{path}: {e.message}")
        return
    if old is not None:
        if old.episode_id is not None:
            batch.replaced_ids.append(old.episode_id)
        else:
            batch.replaced_paths.append(key)
    batch.add(rows.rows)
    report.indexed += 1
    report.recovered += rows.status == "recovered"


def _failed(
    key: str,
    kind: str,
    why: str,
    stat: tuple[int, int, str | None],
    old: store.Known | None,
    batch: store.Batch,
) -> None:
    if old is not None and old.episode_id is not None:
        batch.replaced_ids.append(old.episode_id)
    batch.replaced_paths.append(key)
    batch.errors.append((key, kind, " ".join(why.split()), *stat))


def summary_lines(report: IndexReport, db_path: Path, totals: dict[str, int]) -> list[str]:
    rate = report.files / report.seconds if report.seconds else 0.0
    mb_s = report.bytes_read / 1e6 / report.seconds if report.seconds else 0.0
    errors = len(report.errors) + report.unchanged_errors
    error_detail = f" ({report.unchanged_errors} unchanged)" if report.unchanged_errors else ""
    return [
        f"files      {report.files}",
        f"indexed    {report.indexed}",
        f"skipped    {report.skipped} unchanged",
        f"recovered  {report.recovered} (indexed up to their last complete chunk)",
        f"errors     {errors}{error_detail}" + (" (see the index_errors table)" if errors else ""),
        f"removed    {report.removed} deleted",
        f"index      {db_path}: {totals['episodes']} episodes, {totals['steps']} steps, "
        f"{totals['trajectories']} gripper samples, {totals['clouds']} clouds",
        f"time       {report.seconds:.2f} s, {rate:.1f} files/s, {mb_s:.1f} MB/s read",
    ]
