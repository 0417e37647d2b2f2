"""Logging overhead of `knotlog record`: `python -m bench.logging [--steps N]`.

Runs `knotlog simulate` and `knotlog record --workers 1` on the same seed and step
target side by side, alternating them `--repeats` times (the machine's load drifts),
and reports wall times, their ratio (target <= 1.10) and the MB/s written. Then times
the writer alone, in-process, on one episode's steps kept in memory: per step, and MB/s,
with and without images. Writes bench/results/logging.json (`bench.results`; `--results
DIR` writes there instead). `--max-steps N` cuts every episode after N steps (the smoke
test's tiny size, tests/test_bench_smoke.py).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

from rich.console import Console
from rich.table import Table

from bench import results
from bench.results import at_most, row
from bench.table import figures

REPO = Path(__file__).resolve().parents[1]
TARGET_RATIO = 1.10


def _run(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "knotlog", *args],
        cwd=REPO,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - start


def side_by_side(
    steps: int, seed: int, repeats: int, out: Path, *, max_steps: int | None
) -> tuple[list[float], list[float], int]:
    """(simulate wall s per repeat, record wall s per repeat, bytes recorded)."""
    common = ["--steps", str(steps), "--seed", str(seed), "--progress", "never"]
    if max_steps is not None:
        common += ["--max-steps", str(max_steps)]
    simulate, record = [], []
    for _ in range(repeats):
        simulate.append(_run(["simulate", *common, "--format", "jsonl"]))
        record.append(_run(["record", *common, "--workers", "1", "--out", str(out), "--overwrite"]))
    size = sum(p.stat().st_size for p in out.glob("*.mcap"))
    return simulate, record, size


def writer_alone(
    seed: int, out: Path, *, max_steps: int | None
) -> list[tuple[str, int, float, int]]:
    """(variant, steps, seconds, bytes): one episode simulated, then written from memory."""
    from knotlog.recorder.simulator_import import simulator_import

    with simulator_import():
        from knotlog.recorder.episode import episode_seed, run_episode
        from knotlog.recorder.log.recording import RecordConfig, episode_header
        from knotlog.recorder.log.writer import EpisodeWriter
        from knotlog.recorder.settings import EpisodeSettings

    settings = EpisodeSettings() if max_steps is None else EpisodeSettings(max_steps=max_steps)
    start = time.perf_counter()
    records = list(run_episode(episode_seed(seed, 0), settings, images=True))
    rows = [("simulation", len(records), time.perf_counter() - start, 0)]
    for images in (False, True):
        config = RecordConfig(out, seed, settings, images=images)
        header = episode_header(config, 0)
        path = out / f"writer-{images}.mcap"
        start = time.perf_counter()
        with EpisodeWriter(path, header=header) as writer:
            for record in records:
                writer.write_step(record)
        seconds = time.perf_counter() - start
        rows.append(
            ("with images" if images else "no images", len(records), seconds, writer.bytes_written)
        )
    return rows


def report(
    steps: int,
    simulate: list[float],
    record: list[float],
    size: int,
    writer: list[tuple[str, int, float, int]],
) -> Table:
    sim_s, rec_s = median(simulate), median(record)
    ratio = rec_s / sim_s
    table = figures(f"logging overhead: {steps} steps, `simulate` vs `record --workers 1`")
    runs = ", ".join(f"{s:.1f}" for s in simulate)
    table.add_row("simulate, wall s (median)", f"{sim_s:.2f}", f"runs: {runs}")
    runs = ", ".join(f"{s:.1f}" for s in record)
    table.add_row("record, wall s (median)", f"{rec_s:.2f}", f"runs: {runs}")
    verdict = "meets" if ratio <= TARGET_RATIO else "MISSES"
    table.add_row("record / simulate", f"{ratio:.3f}×", f"{verdict} target <= {TARGET_RATIO:.2f}")
    table.add_row("written, MB", f"{size / 1e6:.2f}", "episode files, no images")
    table.add_row("written, MB/s of record wall time", f"{size / 1e6 / rec_s:.2f}", "")
    (_, sim_steps, sim_seconds, _), *writer = writer
    table.add_row(
        "in-process: simulation, ms per step",
        f"{sim_seconds * 1e3 / max(sim_steps, 1):.0f}",
        f"episode 0, {sim_steps} steps",
    )
    for variant, n, seconds, n_bytes in writer:
        table.add_row(
            f"in-process: 1 + writer / simulation, {variant}",
            f"{1 + seconds / sim_seconds:.3f}×",
            "the overhead without process start-up and load noise",
        )
        table.add_row(
            f"writer alone, {variant}: ms per step",
            f"{seconds * 1e3 / max(n, 1):.1f}",
            f"{n} steps, {n_bytes / 1e6:.2f} MB, incl. fsync",
        )
        table.add_row(f"writer alone, {variant}: MB/s", f"{n_bytes / 1e6 / seconds:.1f}", "")
    return table


def result_rows(
    steps: int,
    simulate: list[float],
    record: list[float],
    size: int,
    writer: list[tuple[str, int, float, int]],
) -> list[results.Row]:
    """The table's figures, machine-readable."""
    sim_s, rec_s = median(simulate), median(record)
    (_, sim_steps, sim_seconds, _), *writer = writer
    runs = f"median of {len(record)}"
    rows = [
        row("steps", steps, "steps", what="the step target of both commands"),
        row("simulate, wall time", sim_s, "s", what=runs),
        row("record --workers 1, wall time", rec_s, "s", what=runs),
        at_most("record / simulate, wall time", rec_s / sim_s, TARGET_RATIO),
        row("written", size / 1e6, "MB", what="episode files, no images"),
        row("written per second of record wall time", size / 1e6 / rec_s, "MB/s"),
        row("in-process simulation", sim_seconds * 1e3 / max(sim_steps, 1), "ms/step"),
    ]
    for variant, n, seconds, n_bytes in writer:
        rows += [
            row(f"in-process 1 + writer / simulation, {variant}", 1 + seconds / sim_seconds,
                "ratio", what="the overhead without process start-up and load noise"),
            row(f"writer alone, {variant}", seconds * 1e3 / max(n, 1), "ms/step",
                what="incl. fsync"),
            row(f"writer alone, {variant}, throughput", n_bytes / 1e6 / seconds, "MB/s"),
        ]  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.logging", description=__doc__)
    parser.add_argument("--steps", type=int, default=30, metavar="N", help="default: 30")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="default: 0")
    parser.add_argument("--repeats", type=int, default=3, metavar="R", help="default: 3")
    parser.add_argument("--max-steps", type=int, metavar="N", help="cut each episode after N")
    results.add_option(parser)
    args = parser.parse_args(argv)
    if min(args.steps, args.repeats, 1 if args.max_steps is None else args.max_steps) <= 0:
        parser.error("--steps, --repeats and --max-steps must be positive")
    out = Path(tempfile.mkdtemp(prefix="knotlog-bench-"))
    try:
        simulate, record, size = side_by_side(
            args.steps, args.seed, args.repeats, out / "logs", max_steps=args.max_steps
        )
        writer = writer_alone(args.seed, out, max_steps=args.max_steps)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    Console().print(report(args.steps, simulate, record, size, writer))
    rows = result_rows(args.steps, simulate, record, size, writer)
    results.report("logging", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
