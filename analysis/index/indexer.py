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
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from analysis.index import store
from analysis.index.files import Outcome, Task, episode_files, process
from recorder.progress import CountProgress, ProgressMode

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
    """Bring the index at `db_path` up to date with the episode files under `roots`."""
    started = time.perf_counter()
    report = IndexReport()
    paths = episode_files(roots)
    report.files = len(paths)
    con = store.open_for_writing(db_path)
    try:
        known = store.known_files(con)
        tasks = _tasks(paths, known, store.next_episode_id(con), db_path, clouds)
        batch = store.Batch()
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
        seen = {task.key for task in tasks}
        db_dir = db_path.resolve().parent
        gone = [k for k in known if k not in seen and not (db_dir / k).exists()]
        store.remove(
            con,
            [i for k in gone if (i := known[k].episode_id) is not None],
            [k for k in gone if known[k].episode_id is None],
        )
        report.removed = len(gone)
        report.totals = store.counts(con)
    finally:
        con.close()
    report.seconds = time.perf_counter() - started
    return report


def _tasks(
    paths: Sequence[Path], known: dict[str, store.Known], next_id: int, db_path: Path, clouds: bool
) -> list[Task]:
    db_dir, tasks = db_path.resolve().parent, []
    for path in paths:
        key = Path(os.path.relpath(path.resolve(), db_dir)).as_posix()
        old = known.get(key)
        if old is not None and old.episode_id is not None:
            episode_id = old.episode_id
        else:
            episode_id, next_id = next_id, next_id + 1
        tasks.append(Task(path, key, old, episode_id, clouds))
    return tasks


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
        warn(f"{task.path}: {why}")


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
        f"removed    {report.removed} deleted",
        f"index      {db_path}: {totals['episodes']} episodes, {totals['steps']} steps, "
        f"{totals['trajectories']} gripper samples, {totals['clouds']} clouds",
        f"time       {report.seconds:.2f} s, {rate:.1f} files/s, {mb_s:.1f} MB/s read",
    ]
