"""`knotlog features` past one process: steps/s with 1 and 2 local workers and with 1
and 2 Ray CPUs, in one run.

`python -m bench.features_scaling` (part of `just bench`). Episode files: 3 recorded now
(at most 4 steps each), or those of `--source DIR`, copied to `--files` files and indexed
once without `--clouds` (the files are read, as on a cluster). Each case computes
`--kinds` into a fresh copy of that index in one `knotlog features` process: with
`--workers K`, or with `--ray --workers K`, a local Ray instance of K CPUs in a network
namespace whose only interface is loopback (tests/ray_support.py). Per case: steps/s as
the command reports it (from its plan to its last row written), the process's wall time,
and for Ray the start-up apart (the instance started and connected) and its tasks. From
them: each way's scaling efficiency from 1 to 2 (rate at 2 / twice the rate at 1), Ray at
1 CPU against 1 local worker, and Ray's overhead per task (its computing time at 1 CPU
less the local worker's, per task). Every case's table is checked equal to the first
one's, row for row and bit for bit. Then what scaling costs: the driver's write rate (the
first case's rows written again by `store.write`, one episode per transaction, into a
fresh copy of the index, in this process), and bytes per step of each kind's vector, of
the `features` table on disk, and of the episode files. Writes
bench/results/features_scaling.json (`--results DIR` writes there instead); `--files`,
`--kinds` and `--cpus` shrink it for the smoke test.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from rich.console import Console

from bench import results
from bench.results import row
from bench.table import figures
from knotlog.analysis.features import store
from knotlog.analysis.features.vectors import FEATURES_DDL, FEATURES_SCHEMA
from tests.index_support import arrow_rows

REPO = Path(__file__).resolve().parents[1]
FILES = 24
KINDS = "tsc,vfh,traj"  # what `just study` computes
CPUS = "1,2"
OVERHEAD_KIND = "traj"  # next to no work per step: what Ray adds per task shows


@dataclass(frozen=True)
class Case:
    way: str  # "local" or "ray"
    cpus: int
    db: Path
    wall_s: float  # the whole process
    steps_per_s: float  # as the command reports it
    startup_s: float = 0.0  # Ray: starting the instance and connecting
    tasks: int = 0

    @property
    def name(self) -> str:
        return f"{self.way}, {self.cpus} {'CPU' if self.way == 'ray' else 'worker'}" + (
            "s" if self.cpus > 1 else ""
        )


def knotlog(*args: str, ray: bool = False) -> str:
    """`knotlog ARGS --progress never`'s output (in a loopback-only namespace for Ray)."""
    command = [sys.executable, "-m", "knotlog", *args, "--progress", "never"]
    if ray:
        from tests.ray_support import LoopbackNamespace  # Ray never leaves loopback

        with LoopbackNamespace() as namespace:
            done = namespace.run(*command, timeout=3600)
    else:
        done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"knotlog {' '.join(args)} failed:\n{done.stderr[-3000:]}")
    return done.stdout


def field(out: str, name: str) -> str:
    (value,) = re.findall(rf"^{name}\s+(.*)$", out, re.M)
    return str(value)


def run_case(index: Path, kinds: str, way: str, cpus: int) -> Case:
    """`knotlog features --kind KINDS` into a fresh copy of `index`, locally or on Ray."""
    db = index.with_name(f"{way}-{cpus}-{kinds.replace(',', '+')}.duckdb")  # paths: relative
    shutil.copyfile(index, db)
    args = ["features", "--db", str(db), "--kind", kinds, "--workers", str(cpus)]
    start = time.perf_counter()
    out = knotlog(*args, *(["--ray"] if way == "ray" else []), ray=way == "ray")
    wall_s = time.perf_counter() - start
    case = Case(way, cpus, db, wall_s, float(field(out, "steps/s")))
    if way == "local":
        return case
    (startup,) = re.findall(r"connected in ([\d.]+) s", field(out, "ray"))
    tasks = int(field(out, "tasks").split()[0])
    return Case(way, cpus, db, wall_s, case.steps_per_s, float(startup), tasks)


def features_table(db: Path) -> pa.Table:
    return arrow_rows(db, "SELECT * FROM features")  # in the order stored


def same_rows(a: pa.Table, b: pa.Table) -> bool:
    """Row for row in the order stored, the vectors' values compared as bytes."""
    lists = ("vector_indices", "vector_values")

    def as_bytes(t: pa.Table, name: str) -> tuple[bytes, bytes, bytes]:
        column = t.column(name).combine_chunks()
        flat = pc.list_flatten(column).to_numpy(zero_copy_only=False)
        lengths = pc.fill_null(pc.list_value_length(column), -1).to_numpy(zero_copy_only=False)
        return flat.tobytes(), lengths.tobytes(), flat.dtype.str.encode()

    same = all(as_bytes(a, name) == as_bytes(b, name) for name in lists)
    return a.drop_columns(list(lists)).equals(b.drop_columns(list(lists))) and same


def write_rate(reference: pa.Table, index: Path) -> float:
    """Seconds to write `reference`'s rows into a fresh copy of `index`, one episode per
    transaction, as the driver does."""
    db = index.with_name("write.duckdb")
    shutil.copyfile(index, db)
    rows = reference.select(FEATURES_SCHEMA.names).cast(FEATURES_SCHEMA)
    ids = rows.column("episode_id").to_numpy()
    bounds = np.flatnonzero(np.diff(ids)) + 1
    episodes = [
        rows.slice(a, b - a) for a, b in zip([0, *bounds], [*bounds, len(ids)], strict=True)
    ]
    con = store.open_index(db)
    try:
        start = time.perf_counter()
        for episode in episodes:
            store.write(con, episode)
        return time.perf_counter() - start
    finally:
        con.close()


def table_size(rows: pa.Table, folder: Path) -> int:
    """Bytes `rows` take as a `features` table on disk: a fresh database holding them,
    checkpointed, less one holding the empty table (an index's own file grows by whole
    blocks and reuses freed ones, so its growth says little)."""
    sizes = []
    for name, table in (("empty", rows.slice(0, 0)), ("full", rows)):
        path = folder / f"{name}.duckdb"
        con = duckdb.connect(str(path))
        con.execute(FEATURES_DDL)
        con.register("incoming", table.select(FEATURES_SCHEMA.names).cast(FEATURES_SCHEMA))
        con.execute("INSERT INTO features SELECT * FROM incoming")
        con.execute("CHECKPOINT")
        con.close()
        sizes.append(path.stat().st_size)
    return sizes[1] - sizes[0]


def prepare(source: Path | None, folder: Path, n_files: int) -> tuple[Path, int]:
    """The index of `n_files` copies of the source's episodes; its size in bytes."""
    if source is None:
        source = folder / "source"
        knotlog("record", "--out", str(source), "--episodes", "3", "--max-steps", "4")
    sources = sorted(source.glob("episode-*.mcap"))
    logs = folder / "logs"
    logs.mkdir()
    for i in range(n_files):
        shutil.copyfile(sources[i % len(sources)], logs / f"episode-{i}.mcap")
    knotlog("index", str(logs))
    return logs / "index.duckdb", sum(p.stat().st_size for p in logs.glob("*.mcap"))


@dataclass(frozen=True)
class Measured:
    n_steps: int
    cases: list[Case]  # --kinds, each way at each CPU count
    overhead: tuple[Case, Case]  # OVERHEAD_KIND, local and Ray at 1
    vector_bytes: dict[str, float]  # kind -> bytes of its vector per step
    table_bytes: int  # the features table's rows on disk (`table_size`)
    log_bytes: int
    write_s: float


def measure(args: argparse.Namespace) -> Measured:
    cpus = [int(n) for n in args.cpus.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        index, log_bytes = prepare(args.source, Path(tmp), args.files)
        cases = [run_case(index, args.kinds, way, n) for way in ("local", "ray") for n in cpus]
        reference = features_table(cases[0].db)
        for case in cases[1:]:
            assert same_rows(features_table(case.db), reference), f"{case.name}: other rows"
        local, ray = (run_case(index, OVERHEAD_KIND, way, 1) for way in ("local", "ray"))
        write_s = write_rate(reference, index)
        table_bytes = table_size(reference, Path(tmp))
    stored = (  # positions int32, values float64
        pc.fill_null(pc.list_value_length(reference.column(name)), 0).to_numpy() * width
        for name, width in (("vector_indices", 4), ("vector_values", 8))
    )
    sizes = sum(stored)
    kinds = reference.column("kind").to_numpy(zero_copy_only=False)
    vector_bytes = {k: float(sizes[kinds == k].mean()) for k in args.kinds.split(",")}
    n_steps = int((kinds == kinds[0]).sum())  # a row per step of each kind
    return Measured(n_steps, cases, (local, ray), vector_bytes, table_bytes, log_bytes, write_s)


def figures_of(m: Measured) -> list[results.Row]:
    rows = []
    for case in m.cases:
        rows.append(row(f"{case.name}: steps/s", case.steps_per_s, "1/s", what="as reported"))
        rows.append(row(f"{case.name}: process wall time", case.wall_s, "s"))
        if case.way == "ray":
            what = "the instance started and connected"
            rows.append(row(f"{case.name}: start-up", case.startup_s, "s", what=what))
            rows.append(row(f"{case.name}: tasks", case.tasks, "tasks"))
    by = {(c.way, c.cpus): c for c in m.cases}
    for way in ("local", "ray"):
        if (way, 1) in by and (way, 2) in by:
            efficiency = by[way, 2].steps_per_s / (2 * by[way, 1].steps_per_s)
            rows.append(row(f"{way}: scaling efficiency, 1 to 2", efficiency, "ratio"))
    if ("local", 1) in by and ("ray", 1) in by:
        ratio = by["ray", 1].steps_per_s / by["local", 1].steps_per_s
        what = "the driver writes while the Ray worker computes; one local worker does both"
        rows.append(row("ray, 1 CPU / local, 1 worker: steps/s", ratio, "ratio", what=what))
    local, ray = m.overhead
    overhead_s = (m.n_steps / ray.steps_per_s - m.n_steps / local.steps_per_s) / ray.tasks
    what = (
        f"--kind {OVERHEAD_KIND}, Ray at 1 CPU against 1 local worker, {ray.tasks} tasks; "
        "each worker's first imports included"
    )
    rows.append(row("ray: overhead per task", 1e3 * overhead_s, "ms", what=what))
    for kind, size in m.vector_bytes.items():
        rows.append(row(f"vector bytes per step: {kind}", size, "B"))
    vectors_mb = m.n_steps * sum(m.vector_bytes.values()) / 1e6
    what = "store.write, one episode per transaction, in one process"
    return [
        *rows,
        row("features table on disk, per step", m.table_bytes / m.n_steps, "B"),
        row("episode files, per step", m.log_bytes / m.n_steps, "B"),
        row("driver writes: steps/s", m.n_steps / m.write_s, "1/s", what=what),
        row("driver writes: MB/s of vectors", vectors_mb / m.write_s, "MB/s"),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.features_scaling", description=__doc__)
    parser.add_argument(
        "--source", type=Path, metavar="DIR", help="episode files to copy (default: 3 recorded now)"
    )
    parser.add_argument(
        "--files", type=int, default=FILES, metavar="N", help=f"copies indexed (default: {FILES})"
    )
    parser.add_argument(
        "--kinds", default=KINDS, metavar="KINDS", help=f"--kind of each case (default: {KINDS})"
    )
    parser.add_argument(
        "--cpus",
        default=CPUS,
        metavar="N,N",
        help=f"workers and Ray CPUs measured (default: {CPUS})",
    )
    results.add_option(parser)
    args = parser.parse_args(argv)
    if args.files <= 0:
        parser.error(f"--files must be positive, got {args.files}")
    m = measure(args)
    what = f"{m.n_steps} steps of {args.files} episode files, --kind {args.kinds}"
    rows = [row("steps", m.n_steps, "steps", what=what), *figures_of(m)]
    table = figures(f"knotlog features, local workers and Ray CPUs: {what}")
    for r in rows[1:]:
        value = r["value"]
        table.add_row(
            r["quantity"], f"{value:,.3g}" if isinstance(value, float) else f"{value:,}", r["unit"]
        )
    Console(width=120).print(table)
    results.report("features_scaling", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
