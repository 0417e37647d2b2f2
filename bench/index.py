"""Index throughput: `python -m bench.index [--files N] [--source DIR]`.

Makes N episode files (default 1,000) by copying a few recorded ones under new names
(recorded with `--episodes 3 --max-steps 3` into a temporary folder, or taken from
`--source`): the copies of one file have the same content, hash and seed, which does not
matter to the indexer (it keys files by path). Then, in the same run, alternating
`--repeats` times: decoding every message of every file with the plain mcap reader and
protobuf (`mcap_protobuf`'s decoder), and `knotlog index` of the same files into a new
database (no `--clouds`, one process). Reports episodes/s, MB/s, and index time / decode time (wall
and CPU; target <= 0.2), the re-run over unchanged files, and the indexer's peak memory
at 100 files and at N, each in a fresh process (max RSS, and tracemalloc's peak of
Python allocations). Both sides' modules are imported before the timed runs. Writes
bench/results/index.json (`bench.results`; `--results DIR` writes there instead). The
smoke test runs it on three files (`--source DIR --files 3 --repeats 1`).
"""

from __future__ import annotations

import argparse
import importlib
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path
from statistics import median

from rich.console import Console
from rich.table import Table

from bench import results
from bench.results import at_most, row
from bench.table import figures

REPO = Path(__file__).resolve().parents[1]
TARGET_RATIO = 0.2


def _clock() -> tuple[float, float]:
    own, children = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    cpu = own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
    return time.perf_counter(), cpu


def _since(start: tuple[float, float]) -> tuple[float, float]:
    now = _clock()
    return now[0] - start[0], now[1] - start[1]


def record_sources(out: Path) -> list[Path]:
    subprocess.run(
        [sys.executable, "-m", "knotlog", "record", "--out", str(out), "--episodes", "3"]
        + ["--max-steps", "3", "--progress", "never"],
        cwd=REPO,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return sorted(out.glob("episode-*.mcap"))


def make_copies(sources: list[Path], folder: Path, n: int) -> list[Path]:
    folder.mkdir(parents=True)
    out = []
    for i in range(n):
        path = folder / f"episode-{i}.mcap"
        shutil.copyfile(sources[i % len(sources)], path)
        out.append(path)
    return out


def decode_everything(files: list[Path], *, file_order: bool = False) -> int:
    """Every message of every file decoded, as the mcap documentation does it
    (`iter_decoded_messages()`: in log-time order), or in file order."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    messages = 0
    for path in files:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _ in reader.iter_decoded_messages(log_time_order=not file_order):
                messages += 1
    return messages


def run_index(folder: Path, db: Path, workers: int) -> int:
    from knotlog.analysis.index.indexer import index

    report = index([folder], db, workers=workers)
    assert not report.errors, report.errors
    return report.indexed


def _import_both() -> None:
    """Both sides' modules imported before anything is timed (importing the indexer's,
    duckdb and pyarrow among them, takes ~0.3 s, the mcap reader's ~0.05 s): the runs
    measure reading files, not starting up."""
    for name in ("mcap.reader", "mcap_protobuf.decoder", "knotlog.analysis.index.indexer"):
        importlib.import_module(name)


def child_memory(folder: Path) -> None:
    """In a fresh process: index `folder`, print peak RSS and tracemalloc peak (MB)."""
    from knotlog.analysis.index.indexer import index

    tracemalloc.start()
    index([folder], folder / "memory.duckdb")
    _, peak = tracemalloc.get_traced_memory()
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"rss_mb": rss_kb / 1024, "python_peak_mb": peak / 1e6}))


def memory(folder: Path) -> dict[str, float]:
    done = subprocess.run(
        [sys.executable, "-m", "bench.index", "--child-memory", str(folder)],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, float] = json.loads(done.stdout.splitlines()[-1])
    return result


Clock = tuple[float, float]  # (wall s, CPU s), as `_since` measures


@dataclass(frozen=True)
class Measured:
    """One run's measurements: per repeat for decode and index, once for the others,
    and the peak memory (`memory`'s figures) at 100 files and at all of them."""

    files: int
    size: int
    sources: int
    workers: int
    messages: int
    decode: list[Clock]
    indexed: list[Clock]
    rerun: Clock
    file_order: Clock
    two_workers: Clock
    memory: list[tuple[int, dict[str, float]]]

    @property
    def decode_median(self) -> Clock:
        return median(w for w, _ in self.decode), median(c for _, c in self.decode)

    @property
    def index_median(self) -> Clock:
        return median(w for w, _ in self.indexed), median(c for _, c in self.indexed)


def report(m: Measured) -> Table:
    table = figures(
        f"knotlog index: {m.files} files ({m.size / 1e6:.0f} MB), copies of "
        f"{m.sources} recorded episodes, --workers {m.workers}"
    )
    (dec_wall, dec_cpu), (ix_wall, ix_cpu) = m.decode_median, m.index_median
    table.add_row(
        "decode every message, wall s",
        f"{dec_wall:.2f}",
        f"{m.messages} messages; runs " + ", ".join(f"{w:.1f}" for w, _ in m.decode),
    )
    table.add_row(
        "knotlog index, wall s",
        f"{ix_wall:.2f}",
        "runs " + ", ".join(f"{w:.1f}" for w, _ in m.indexed),
    )
    table.add_row("index: episodes/s", f"{m.files / ix_wall:.0f}", "wall")
    table.add_row("index: MB/s", f"{m.size / 1e6 / ix_wall:.0f}", "wall")
    for name, ratio in (("wall", ix_wall / dec_wall), ("CPU", ix_cpu / dec_cpu)):
        verdict = "meets" if ratio <= TARGET_RATIO else "MISSES"
        table.add_row(
            f"index / decode, {name} time", f"{ratio:.3f}", f"{verdict} target <= {TARGET_RATIO}"
        )
    table.add_row(
        "decode every message in file order, wall s",
        f"{m.file_order[0]:.2f}",
        f"index / this: {ix_wall / m.file_order[0]:.3f} (log_time_order=False)",
    )
    table.add_row(
        "knotlog index --workers 2, wall s",
        f"{m.two_workers[0]:.2f}",
        f"index / decode: {m.two_workers[0] / dec_wall:.3f} (2 processes read files)",
    )
    table.add_row(
        "re-run, all unchanged: wall s", f"{m.rerun[0]:.2f}", "reads and hashes every file"
    )
    for n, mem in m.memory:
        table.add_row(
            f"peak memory at {n} files, MB",
            f"{mem['rss_mb']:.0f}",
            f"max RSS; Python allocations peak {mem['python_peak_mb']:.1f} MB",
        )
    return table


def result_rows(m: Measured) -> list[results.Row]:
    """The table's figures, machine-readable."""
    (dec_wall, dec_cpu), (ix_wall, ix_cpu) = m.decode_median, m.index_median
    runs = f"median of {len(m.indexed)}"
    rows = [
        row("files", m.files, "files", what=f"copies of {m.sources} recorded episodes"),
        row("size", m.size / 1e6, "MB"),
        row("messages", m.messages, "messages"),
        row("decode every message, wall time", dec_wall, "s", what=f"mcap + protobuf, {runs}"),
        row(f"knotlog index --workers {m.workers}, wall time", ix_wall, "s", what=runs),
        row("index: episodes per second", m.files / ix_wall, "1/s"),
        row("index: throughput", m.size / 1e6 / ix_wall, "MB/s"),
        at_most("index / decode, wall time", ix_wall / dec_wall, TARGET_RATIO),
        at_most("index / decode, CPU time", ix_cpu / dec_cpu, TARGET_RATIO),
        row("index / decode in file order, wall time", ix_wall / m.file_order[0], "ratio",
            what="log_time_order=False"),
        row("index --workers 2 / decode, wall time", m.two_workers[0] / dec_wall, "ratio"),
        row("re-run, all unchanged, wall time", m.rerun[0], "s",
            what="reads and hashes every file"),
    ]  # fmt: skip
    for n, mem in m.memory:
        rows.append(row(f"peak memory at {n} files", mem["rss_mb"], "MB", what="max RSS"))
        rows.append(row(f"Python allocations peak at {n} files", mem["python_peak_mb"], "MB"))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.index", description=__doc__)
    parser.add_argument("--files", type=int, default=1000, metavar="N", help="default: 1000")
    parser.add_argument("--source", type=Path, metavar="DIR", help="episode files to copy")
    parser.add_argument("--repeats", type=int, default=2, metavar="R", help="default: 2")
    parser.add_argument("--workers", type=int, default=1, metavar="K", help="default: 1")
    parser.add_argument("--child-memory", type=Path, help=argparse.SUPPRESS)
    results.add_option(parser)
    args = parser.parse_args(argv)
    if args.child_memory is not None:
        child_memory(args.child_memory)
        return 0
    work = Path(tempfile.mkdtemp(prefix="knotlog-bench-index-"))
    try:
        if args.source is not None:
            sources = sorted(args.source.glob("episode-*.mcap"))[:10]
        else:
            sources = record_sources(work / "recorded")
        files = make_copies(sources, work / "many", args.files)
        small = min(100, args.files)  # the smaller memory figure: 100 files, or all
        make_copies(sources, work / "hundred", small)
        size = sum(p.stat().st_size for p in files)
        _import_both()
        decode, indexed = [], []
        for r in range(args.repeats):
            start = _clock()
            messages = decode_everything(files)
            decode.append(_since(start))
            db = work / f"index-{r}.duckdb"
            start = _clock()
            assert run_index(work / "many", db, args.workers) == len(files)
            indexed.append(_since(start))
        start = _clock()
        run_index(work / "many", db, args.workers)
        rerun = _since(start)
        start = _clock()
        decode_everything(files, file_order=True)
        file_order = _since(start)
        start = _clock()
        run_index(work / "many", work / "workers.duckdb", 2)
        two_workers = _since(start)
        mem_small, mem_large = memory(work / "hundred"), memory(work / "many")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    measured = Measured(
        files=len(files),
        size=size,
        sources=len(sources),
        workers=args.workers,
        messages=messages,
        decode=decode,
        indexed=indexed,
        rerun=rerun,
        file_order=file_order,
        two_workers=two_workers,
        memory=[(small, mem_small), (len(files), mem_large)],
    )
    Console(width=120).print(report(measured))
    results.report("index", result_rows(measured), prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
