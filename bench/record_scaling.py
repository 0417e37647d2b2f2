"""How `knotlog record` scales: `python -m bench.record_scaling [--episodes N] [--max-steps N]
[--passes P]`.

Records the same episodes (seed 0, `--episodes` of at most `--max-steps` steps) with 1
and 2 local worker processes and as Ray tasks with 1 and 2 CPUs, all in one run: each
pass records them once per configuration, the passes alternately in this order and
backwards, so that a load drifting over the run weighs on every configuration alike.
Each Ray recording has a local Ray instance of its own, of 1 or 2 CPUs (its start-up is
a figure of its own), all in a network namespace whose only interface is loopback. Each
recording is driven as `knotlog record` drives it (`dispatch.record_scheduled` on a
`workers.Pool` or a `ray_workers.RayPool`), and all must give the same files.

Per configuration: the time to the first finished episode (worker processes started, the
simulator imported, one episode), the steady state and the wall time. The steady state
is CPUs x steps / busy seconds over the episodes after each worker's first: an episode is
busy from its start (`pool.start`) to its file written, so neither the workers' start-up
nor the idle tail (one worker left recording the last episode) counts, and CPUs
recording side by side slow each other's episodes as they would on a cluster's node.
(Steps finished after the first episode over the time since, the estimate before, counts
the second worker's first episode without its time: it read local workers' speed-up
1 -> 2 as 2.19 on an idle 2-core machine.) Then the speed-ups from 1 to 2, the scaling
efficiency of Ray against local workers' (the ratio of the speed-ups, target >= 0.9) and
Ray's overhead per task (its busy seconds per episode at 1 CPU less local's). Writes
bench/results/record_scaling.json (`bench.results`; `--results DIR` writes there
instead).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from bench import results
from bench.results import at_least, row
from bench.table import figures

REPO = Path(__file__).resolve().parents[1]
TARGET_EFFICIENCY = 0.9  # Ray's scaling efficiency over local workers', 1 -> 2 CPUs
CONFIGURATIONS = (("local", 1), ("ray", 1), ("local", 2), ("ray", 2))
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}


@dataclasses.dataclass(frozen=True)
class Timing:
    """One recording: each episode's start and finish (s from the start of the
    recording) and steps, the wall time, a digest of the files, and (Ray) the instance's
    start-up."""

    kind: str
    cpus: int
    episodes: list[tuple[float, float, int]]  # (started_s, finished_s, steps), by start
    wall_s: float
    digest: str
    start_up_s: float = 0.0  # Ray's: its instance started and checked, before the pool

    @property
    def steady(self) -> tuple[int, int, float]:
        """(episodes, steps, busy seconds) of the episodes after each worker's first (the
        first `cpus` started): the steady state, once the workers have started."""
        rest = sorted(self.episodes)[self.cpus :]
        return len(rest), sum(n for _, _, n in rest), sum(end - start for start, end, _ in rest)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


@dataclasses.dataclass(frozen=True)
class Configuration:
    """A configuration's recordings, one per pass, taken together."""

    kind: str
    cpus: int
    passes: list[Timing]

    @property
    def label(self) -> str:
        return f"{'local workers' if self.kind == 'local' else 'Ray CPUs'}: {self.cpus}"

    @property
    def steps(self) -> int:
        return sum(steps for t in self.passes for _, _, steps in t.episodes)

    @property
    def first_s(self) -> float:
        return _mean([min(end for _, end, _ in t.episodes) for t in self.passes])

    @property
    def wall_s(self) -> float:
        return _mean([t.wall_s for t in self.passes])

    @property
    def start_up_s(self) -> float:
        return _mean([t.start_up_s for t in self.passes])

    @property
    def steady_steps_per_s(self) -> float:
        """CPUs x steps / busy seconds of the episodes after each worker's first."""
        steady = [t.steady for t in self.passes]
        busy_s = max(sum(s for _, _, s in steady), 1e-9)
        return self.cpus * sum(steps for _, steps, _ in steady) / busy_s

    @property
    def steady_s_per_episode(self) -> float:
        """Busy seconds per episode after each worker's first."""
        steady = [t.steady for t in self.passes]
        return sum(s for _, _, s in steady) / max(sum(n for n, _, _ in steady), 1)


def _digest(out: Path) -> str:
    sha = hashlib.sha256()
    for path in sorted(out.glob("*.mcap")):
        sha.update(path.name.encode() + path.read_bytes())
    return sha.hexdigest()


class _Started:
    """`pool` with the time each episode was started (s since `origin`): what the
    dispatcher does is unchanged."""

    def __init__(self, pool: Any, origin: float) -> None:
        self.pool, self.origin, self.at = pool, origin, {}

    def __enter__(self) -> _Started:
        self.pool.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.pool.__exit__(*exc)

    def has_room(self) -> bool:
        return bool(self.pool.has_room())

    def start(self, index: int) -> None:
        self.at[index] = time.perf_counter() - self.origin
        self.pool.start(index)

    def running(self) -> bool:
        return bool(self.pool.running())

    def event(self) -> Any:
        return self.pool.event()


def _record(config: Any, pool: Any, *, kind: str, cpus: int, episodes: int) -> Timing:
    from knotlog.recorder.log.dispatch import record_scheduled
    from knotlog.recorder.log.schedule import Schedule

    done_at: list[tuple[int, float, int]] = []
    start = time.perf_counter()
    timed = _Started(pool, start)
    record_scheduled(
        Schedule(steps=None, episodes=episodes),
        timed,
        on_step=lambda index, result: None,
        on_done=lambda d: done_at.append((d.index, time.perf_counter() - start, d.steps)),
    )
    wall = time.perf_counter() - start
    spans = sorted((timed.at[index], end, steps) for index, end, steps in done_at)
    return Timing(kind, cpus, spans, wall, _digest(config.out))


def drive(episodes: int, max_steps: int, passes: int, scratch: Path) -> list[dict[str, Any]]:
    """The four recordings of each pass, in this process (inside the namespace), each Ray
    one on a local Ray instance of its own: their timings."""
    from knotlog.core.cluster import LOCAL, ray_session
    from knotlog.recorder.log.ray_workers import RayPool
    from knotlog.recorder.log.recording import RecordConfig
    from knotlog.recorder.log.workers import Pool
    from knotlog.recorder.simulator_import import simulator_import

    with simulator_import():
        from knotlog.recorder.settings import EpisodeSettings

    timings = []
    for repeat in range(passes):  # forwards, then backwards: a drifting load cancels out
        order = CONFIGURATIONS if repeat % 2 == 0 else CONFIGURATIONS[::-1]
        for kind, cpus in order:
            out = scratch / f"{kind}-{cpus}-{repeat}"
            out.mkdir()
            config = RecordConfig(out, 0, EpisodeSettings(max_steps=max_steps))
            if kind == "local":
                pool: Any = Pool(config, cpus)
                timing = _record(config, pool, kind=kind, cpus=cpus, episodes=episodes)
            else:
                start = time.perf_counter()
                with ray_session(LOCAL, local_cpus=cpus) as session:
                    start_up = time.perf_counter() - start
                    pool = RayPool(session, config)
                    timing = _record(config, pool, kind=kind, cpus=cpus, episodes=episodes)
                timing = dataclasses.replace(timing, start_up_s=start_up)
            timings.append(dataclasses.asdict(timing))
    return timings


def _in_namespace(args: list[str]) -> list[str]:
    """`args` run in a new network namespace with loopback up (Ray must not listen on
    this machine's interfaces): as root, or in a user namespace of one's own."""
    script = 'ip link set lo up && exec "$@"'
    for unshare in (["unshare", "-n"], ["unshare", "-r", "-n"]):
        probe = subprocess.run([*unshare, "true"], capture_output=True, check=False)
        if probe.returncode == 0:
            return [*unshare, "sh", "-c", script, "sh", *args]
    raise SystemExit("bench.record_scaling: cannot make a network namespace (unshare -n)")


def measure(episodes: int, max_steps: int, passes: int) -> list[Configuration]:
    """Run `drive` in a namespace; the configurations, in their first pass's order."""
    scratch = Path(tempfile.mkdtemp(prefix="knotlog-bench-"))
    try:
        answer = scratch / "timings.json"
        driver = [sys.executable, "-m", "bench.record_scaling", "--drive", str(answer)]
        options = [f"--episodes={episodes}", f"--max-steps={max_steps}", f"--passes={passes}"]
        subprocess.run(_in_namespace([*driver, *options]), cwd=REPO, check=True,
                       env={**os.environ, **RAY_ENV}, stdout=subprocess.DEVNULL)  # fmt: skip
        measured = json.loads(answer.read_text())
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    timings = [Timing(**{**t, "episodes": [tuple(e) for e in t["episodes"]]}) for t in measured]
    if len({t.digest for t in timings}) != 1:
        raise SystemExit("bench.record_scaling: the configurations recorded different files")
    return [
        Configuration(kind, cpus, [t for t in timings if (t.kind, t.cpus) == (kind, cpus)])
        for kind, cpus in CONFIGURATIONS
    ]


def result_rows(
    episodes: int, max_steps: int, passes: int, configurations: list[Configuration]
) -> list[results.Row]:
    by = {(c.kind, c.cpus): c for c in configurations}
    local_up = by["local", 2].steady_steps_per_s / by["local", 1].steady_steps_per_s
    ray_up = by["ray", 2].steady_steps_per_s / by["ray", 1].steady_steps_per_s
    overhead = by["ray", 1].steady_s_per_episode - by["local", 1].steady_s_per_episode
    rows = [
        row("episodes", episodes, "episodes", what=f"seed 0, at most {max_steps} steps each"),
        row("passes", passes, "passes", what="each configuration recorded them once a pass"),
        row("steps per configuration", configurations[0].steps, "steps", what="all passes"),
    ]
    for t in configurations:
        if t.kind == "ray":
            rows.append(row(f"{t.label}, Ray instance start-up", t.start_up_s, "s",
                            what="ray.init and the workers' knotlog checked"))  # fmt: skip
        rows += [
            row(f"{t.label}, to the first episode", t.first_s, "s",
                what="workers started, simulator imported, one episode"),
            row(f"{t.label}, steady state", t.steady_steps_per_s, "steps/s",
                what="CPUs x steps / busy s, after each worker's first episode"),
            row(f"{t.label}, wall time", t.wall_s, "s", what="mean of the passes"),
        ]  # fmt: skip
    rows += [
        row("local workers: speed-up 1 -> 2", local_up, "ratio", what="steady state"),
        row("Ray: speed-up 1 -> 2 CPUs", ray_up, "ratio", what="steady state"),
        at_least("Ray scaling efficiency / local workers'", ray_up / local_up,
                 TARGET_EFFICIENCY, what="ratio of the two speed-ups"),
        row("Ray overhead per task", overhead, "s", what="s per episode at 1 CPU, less local's"),
        row("Ray overhead per task, share of an episode",
            overhead / by["local", 1].steady_s_per_episode, "share"),
    ]  # fmt: skip
    return rows


def report(rows: list[results.Row]) -> Table:
    table = figures("`knotlog record`: local workers against Ray tasks, 1 and 2 CPUs")
    for r in rows:
        value = r["value"]
        shown = f"{value:.1%}" if r["unit"] == "share" else f"{value:,.3g} {r['unit']}"
        note = r.get("what", "")
        if "target" in r:
            note = f"{'meets' if r['met'] else 'MISSES'} target {r['target']}; {note}"
        table.add_row(r["quantity"], shown, note)
    return table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.record_scaling", description=__doc__)
    parser.add_argument("--episodes", type=int, default=10, metavar="N", help="default: 10")
    parser.add_argument("--max-steps", type=int, default=4, metavar="N", help="default: 4")
    parser.add_argument("--passes", type=int, default=2, metavar="P", help="default: 2")
    parser.add_argument("--drive", type=Path, metavar="FILE", help=argparse.SUPPRESS)
    results.add_option(parser)
    args = parser.parse_args(argv)
    if min(args.max_steps, args.passes) <= 0 or args.episodes < 2:
        parser.error("--max-steps and --passes must be positive, --episodes at least 2")
    if args.drive is not None:  # the recordings themselves, inside the namespace
        with tempfile.TemporaryDirectory(dir=args.drive.parent) as scratch:
            measured = drive(args.episodes, args.max_steps, args.passes, Path(scratch))
        args.drive.write_text(json.dumps(measured))
        return 0
    configurations = measure(args.episodes, args.max_steps, args.passes)
    rows = result_rows(args.episodes, args.max_steps, args.passes, configurations)
    Console().print(report(rows))
    (headline,) = (r for r in rows if "target" in r)
    print(f"{headline['quantity']}: {headline['value']:.3f} (target {headline['target']})")
    results.report("record_scaling", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
