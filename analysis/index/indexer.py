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

import contextlib
import functools
import multiprocessing
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import duckdb

from knotlog.analysis.index import database, keys, store, tables
from knotlog.analysis.index.files import Found, Outcome, Task, episode_files, process, skipped_link
from knotlog.core import output_files
from knotlog.core.progress import CountProgress, ProgressMode
from knotlog.core.terminal import printable

DB_NAME = "index.duckdb"
BATCH_FILES, BATCH_ROWS = 256, 400_000  # a transaction's size, bounding memory
MIN_FILES_PER_WORKER = 32  # below this, worker processes cost more than they save


@dataclass
class IndexReport:
    files: int = 0
    indexed: int = 0
    recovered: int = 0  # of `indexed`
    skipped: int = 0
    removed: int = 0
    errors: list[tuple[str, str, str]] = field(default_factory=list)  # new: path, kind, why
    unchanged_errors: int = 0  # files known to be damaged, unchanged since
    links: list[tuple[str, str]] = field(default_factory=list)  # not followed: path, why
    bytes_read: int = 0
    seconds: float = 0.0
    totals: dict[str, int] = field(default_factory=dict)  # rows per table, at the end


def index(
    roots: Sequence[Path],
    db_path: Path,
    *,
    clouds: bool = False,
    workers: int = 1,
    progress: ProgressMode = "never",
    warn: Callable[[str], None] = lambda line: None,
) -> IndexReport:
    """Bring the index at `db_path` up to date with the episode files under `roots`. A new
    index is built under a temporary name and renamed when complete; a write DuckDB
    refuses (a full disk) is a one-line `KnotlogError`, and leaves an existing index as
    its last complete transaction left it."""
    started = time.perf_counter()
    database.database_name(db_path)  # refused before anything is read
    found = episode_files(roots)
    run = functools.partial(
        _index, found, shown=db_path, clouds=clouds, workers=workers, progress=progress, warn=warn
    )
    if db_path.exists():
        report = run(db_path)
    else:
        with output_files.writing(db_path, made=False, companions=(".wal",)) as temporary:
            report = run(temporary)
    report.seconds = time.perf_counter() - started
    return report


def _index(
    found: Found,
    db_path: Path,
    *,
    shown: Path,  # db_path's name in messages (the final one, when db_path is temporary)
    clouds: bool,
    workers: int,
    progress: ProgressMode,
    warn: Callable[[str], None],
) -> IndexReport:
    report = IndexReport(files=len(found.files))
    con = store.open_for_writing(db_path, shown=shown)
    try:
        known = store.known_files(con)
        db_dir = db_path.resolve().parent
        tasks = _tasks(found.files, known, store.next_episode_id(con), db_dir, clouds)
        batch = store.Batch()
        links = _links(found.links, known, db_dir, batch=batch, report=report, warn=warn)
        with (
            CountProgress(len(tasks), label="indexing", unit="files", mode=progress) as bar,
            _outcomes(tasks, workers) as outcomes,
            ThreadPoolExecutor(1, thread_name_prefix="index-writer") as writer,
        ):
            # A batch is written by a thread (DuckDB works without the GIL) while the next
            # is read; at most two batches are held.
            written: Future[None] | None = None
            for done, outcome in enumerate(outcomes, 1):
                _apply(outcome, batch, report, warn)
                # Towards the end batches shrink (to no more than twice the files left to
                # read), so that each is written while the files after it are read, and
                # little is left to write after the last one.
                tail = len(batch) >= 2 * (len(tasks) - done) and len(batch) > 0
                if len(batch) >= BATCH_FILES or batch.n_rows >= BATCH_ROWS or tail:
                    if written is not None:
                        written.result()
                    written = writer.submit(store.write, con, batch)
                    batch = store.Batch()
                bar.advance()
            if written is not None:
                written.result()
        store.write(con, batch)
        seen = {task.key for task in tasks} | links
        gone = [k for k in known if k not in seen and _gone(k, known[k], db_dir)]
        store.remove(
            con,
            [i for k in gone if (i := known[k].episode_id) is not None],
            [k for k in gone if known[k].episode_id is None],
        )
        report.removed = len(gone)
        report.totals = store.counts(con)
    except duckdb.Error as e:
        raise database.write_failed(shown, e) from e
    finally:
        con.close()
    return report


def _tasks(
    paths: Sequence[Path], known: dict[str, store.Known], next_id: int, db_dir: Path, clouds: bool
) -> list[Task]:
    tasks = []
    for path in paths:
        key = keys.file_key(path, db_dir)
        old = known.get(key)
        if old is not None and old.episode_id is not None:
            episode_id = old.episode_id
        else:
            episode_id, next_id = next_id, next_id + 1
        tasks.append(Task(path, key, old, episode_id, clouds))
    return tasks


def _links(
    links: Sequence[tuple[Path, str]],
    known: dict[str, store.Known],
    db_dir: Path,
    *,
    batch: store.Batch,
    report: IndexReport,
    warn: Callable[[str], None],
) -> set[str]:
    """An `index_errors` row (kind `link`) in `batch` for each link not followed, in place
    of what the index held under its name; their keys. A new one gets a warning."""
    found = set()
    for path, why in links:
        key = keys.file_key(path, db_dir, follow=False)
        old = known.get(key)
        if old is not None and old.episode_id is not None:
            batch.replaced_ids.append(old.episode_id)
        if old is not None:
            batch.replaced_paths.append(key)
        batch.errors.append((key, tables.LINK_KIND, why, 0, 0, None))
        report.links.append((key, why))
        found.add(key)
        if old is None or old.kind != tables.LINK_KIND:
            warn(f"{printable(path)}: {why}")
    return found


def _gone(key: str, old: store.Known, db_dir: Path) -> bool:
    """Whether the rows under `key`, which this run did not meet, are to be removed: its
    file no longer exists (or, for a link's row, the link is no longer one not followed)."""
    path = keys.file_path(key, db_dir)
    if old.kind == tables.LINK_KIND:
        return skipped_link(path) is None
    return not (keys.is_current(key, db_dir) and path.exists())


@contextlib.contextmanager
def _outcomes(tasks: Sequence[Task], workers: int) -> Iterator[Iterator[Outcome]]:
    """`process` of every task, in order: in this process, or in `workers` processes when
    there are enough files to pay for starting them."""
    workers = min(workers, len(tasks) // MIN_FILES_PER_WORKER)
    if workers <= 1:
        yield map(process, tasks)
        return
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield pool.imap(process, tasks, chunksize=4)


def _apply(
    outcome: Outcome, batch: store.Batch, report: IndexReport, warn: Callable[[str], None]
) -> None:
    task, old = outcome.task, outcome.task.old
    report.bytes_read += outcome.size_bytes
    if outcome.skipped and old is not None:
        if old.mtime_ns != outcome.mtime_ns:
            batch.mtimes.append((task.key, outcome.mtime_ns))
        if old.episode_id is None:
            report.unchanged_errors += 1
        else:
            report.skipped += 1
        return
    if old is not None and old.episode_id is not None:
        batch.replaced_ids.append(old.episode_id)
    if old is not None:
        batch.replaced_paths.append(task.key)
    if outcome.rows is not None:
        batch.add(outcome.rows)
        report.indexed += 1
        report.recovered += outcome.rows.status == "recovered"
    elif outcome.error is not None:
        why = " ".join(outcome.error.message.split())
        stat = (outcome.size_bytes, outcome.mtime_ns, outcome.content_hash)
        batch.errors.append((task.key, outcome.error.kind, why, *stat))
        report.errors.append((task.key, outcome.error.kind, why))
        warn(f"{printable(task.path)}: {printable(why)}")


def summary_lines(report: IndexReport, db_path: Path) -> list[str]:
    totals = report.totals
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
        f"links      {len(report.links)} not followed"
        + (" (dangling, loops or to folders; see the index_errors table)" if report.links else ""),
        f"removed    {report.removed} deleted",
        f"index      {printable(db_path)}: {totals['episodes']} episodes, {totals['steps']} steps, "
        f"{totals['trajectories']} gripper samples, {totals['clouds']} clouds",
        f"time       {report.seconds:.2f} s, {rate:.1f} files/s, {mb_s:.1f} MB/s read",
    ]
