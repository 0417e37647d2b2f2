"""Where a simulated step's time goes: `python -m bench.simulation [--steps N]`.

Runs the default episodes until they hold N steps, timing physics, rendering, point-cloud
processing, perception (rope estimation) and the policy's own work (its memory, choosing
the primitive, planning) by wrapping the functions `knotlog.recorder.episode` calls; then times
raw pybullet stepping of the same world, and prints both side by side. Times are
exclusive: a timed call made inside another timed call counts only once. Writes
bench/results/simulation.json (`bench.results`; `--results DIR` writes there instead).
`--max-steps` and `--raw-ticks` shrink it for the smoke test (tests/test_bench_smoke.py).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import ParamSpec, TypeVar

from rich.console import Console
from rich.table import Table

from bench import results
from bench.results import at_most, row

P = ParamSpec("P")
R = TypeVar("R")

RAW_TICKS = 2400
PROJECTED_STEPS = 300
ROPE_HALF_EXTENT_M = (0.45, 0.33)  # as recorder.episode draws its ropes
# (bucket, defining module, function); World.step is timed as "physics" separately.
TIMED_FUNCTIONS = (
    ("rendering", "knotlog.recorder.camera", "render"),
    ("point cloud", "knotlog.recorder.camera", "scene_cloud"),
    ("perception", "knotlog.recorder.perception", "estimate_rope"),
)
# (bucket, class path, methods): the policy's memory, choice and planning, less perception.
TIMED_METHODS = (("policy", "knotlog.recorder.policy", "ScriptedPolicy", ("act", "learn")),)
BUCKETS = (
    "physics",
    *(bucket for bucket, _, _ in TIMED_FUNCTIONS),
    *(bucket for bucket, *_ in TIMED_METHODS),
)
TIMED_NAMES = {
    "physics": "World.step",
    **{bucket: name for bucket, _, name in TIMED_FUNCTIONS},
    "policy": "ScriptedPolicy.act/learn: memory, choice, planning",
    "other": "the rest",
}
POLICY_TARGET = 0.05  # perception and the policy's memory and planning, of a step's time


class Timers:
    """Exclusive wall seconds per bucket, and the simulated time `World.step` advanced."""

    def __init__(self, buckets: Iterable[str] = BUCKETS) -> None:
        self.seconds = dict.fromkeys(buckets, 0.0)
        self.simulated_ns = 0
        self.ticks = 0  # stepped by physics
        self.coasted_ticks = 0  # advanced without physics (see recorder.executor)
        self._children: list[float] = []  # per open timed call: time spent in timed callees

    def wrap(self, bucket: str, fn: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(fn)
        def timed(*args: P.args, **kwargs: P.kwargs) -> R:
            self._children.append(0.0)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                self.seconds[bucket] += elapsed - self._children.pop()
                if self._children:
                    self._children[-1] += elapsed

        return timed


@contextlib.contextmanager
def instrumented(timers: Timers) -> Iterator[None]:
    """Patch the timed functions wherever a recorder module holds them; undo on exit."""
    from knotlog.recorder.world import World

    importlib.import_module("knotlog.recorder.episode")  # its namespace must exist before patching

    undo: list[tuple[object, str, object]] = []
    original_step = World.step
    timed_step = timers.wrap("physics", original_step)

    original_coast = World.coast

    def step(self: World, n: int = 1) -> None:
        timers.simulated_ns += n * self.physics.time_step_ns
        timers.ticks += n
        timed_step(self, n)

    def coast(self: World) -> None:
        timers.coasted_ticks += 1
        original_coast(self)

    undo.append((World, "step", original_step))
    undo.append((World, "coast", original_coast))
    World.step = step  # type: ignore[method-assign]
    World.coast = coast  # type: ignore[method-assign]
    for bucket, module_name, class_name, methods in TIMED_METHODS:
        owner = getattr(importlib.import_module(module_name), class_name)
        for method in methods:
            original = getattr(owner, method)
            undo.append((owner, method, original))
            setattr(owner, method, timers.wrap(bucket, original))
    for bucket, module_name, name in TIMED_FUNCTIONS:
        original = getattr(importlib.import_module(module_name), name)
        wrapped = timers.wrap(bucket, original)
        for module_key, module in list(sys.modules.items()):
            if module_key.startswith("recorder") and getattr(module, name, None) is original:
                undo.append((module, name, original))
                setattr(module, name, wrapped)
    try:
        yield
    finally:
        for owner, name, original in reversed(undo):
            setattr(owner, name, original)


def raw_physics(ticks: int = RAW_TICKS) -> tuple[float, float]:
    """(wall s, simulated s) of stepping a world holding one resting rope."""
    import numpy as np

    from knotlog.recorder.rope import random_centreline
    from knotlog.recorder.world import World

    with World() as world:
        rng = np.random.default_rng(0)
        world.place_rope(
            random_centreline(rng, world.rope_params, half_extent_m=ROPE_HALF_EXTENT_M)
        )
        start = time.perf_counter()
        world.step(ticks)
        wall_s = time.perf_counter() - start
        return wall_s, ticks * world.physics.time_step_ns * 1e-9


def run_episodes(n_steps: int, timers: Timers, *, max_steps: int | None) -> tuple[int, float]:
    """(steps, wall s) of the default episodes from seed 0 until they hold `n_steps`
    (each cut after `max_steps`, when given)."""
    from knotlog.recorder import episode
    from knotlog.recorder.settings import EpisodeSettings

    settings = EpisodeSettings() if max_steps is None else EpisodeSettings(max_steps=max_steps)
    steps = 0
    start = time.perf_counter()
    with instrumented(timers):
        for _, records in episode.iter_episodes(0, settings, steps=n_steps, episodes=None):
            steps += sum(1 for _ in records)
    return steps, time.perf_counter() - start


def report(steps: int, wall_s: float, timers: Timers, raw: tuple[int, float, float]) -> Table:
    raw_ticks, raw_wall_s, raw_sim_s = raw
    raw_rt = raw_sim_s / raw_wall_s  # simulated seconds per wall second, physics alone
    sim_s = timers.simulated_ns * 1e-9
    raw_equivalent_s = sim_s / raw_rt  # what raw physics would need for the same sim time
    table = Table(title=f"simulation: {steps} steps of the default episodes")
    for column in ("quantity", "value", "ratio vs raw physics"):
        table.add_column(column, justify="left" if column == "quantity" else "right")
    ticks_per_s = raw_ticks / raw_wall_s
    table.add_row("raw physics, ticks/s", f"{ticks_per_s:,.0f}", "1.00×")
    table.add_row("raw physics, sim s per wall s", f"{raw_rt:.2f}", "1.00×")
    table.add_row("episodes, steps/s", f"{steps / wall_s:.3f}", "")
    table.add_row(
        "episodes, sim s per wall s", f"{sim_s / wall_s:.3f}", f"{sim_s / wall_s / raw_rt:.3f}×"
    )
    physics_s = timers.seconds["physics"]
    if physics_s > 0:
        rate = timers.simulated_ns * 1e-9 / physics_s / raw_rt
        table.add_row("episodes, physics ticks/s", f"{ticks_per_s * rate:,.0f}", f"{rate:.2f}×")
    all_ticks = timers.ticks + timers.coasted_ticks
    if all_ticks:
        table.add_row(
            "ticks coasted (grippers high, rope at rest: no physics)",
            f"{timers.coasted_ticks:,} of {all_ticks:,} ({timers.coasted_ticks / all_ticks:.0%})",
            "",
        )
    other_s = wall_s - sum(timers.seconds.values())
    for bucket, seconds in [*timers.seconds.items(), ("other", other_s)]:
        ratio = f"{seconds / raw_equivalent_s:.2f}×" if raw_equivalent_s > 0 else "-"
        table.add_row(
            f"time: {bucket} ({TIMED_NAMES[bucket]})",
            f"{seconds:.2f} s ({seconds / wall_s:.0%})",
            ratio,
        )
    mind = mind_seconds(timers)
    table.add_row(
        f"perception + policy, of a step (target <= {POLICY_TARGET:.0%})",
        f"{mind / wall_s:.1%} ({mind / max(steps, 1) * 1e3:.0f} ms a step)",
        "",
    )
    table.caption = "time ratios: against raw physics stepping the same simulated time"
    return table


def mind_seconds(timers: Timers) -> float:
    """The robot's own thinking: perception and the policy (held to POLICY_TARGET)."""
    return timers.seconds["perception"] + timers.seconds["policy"]


def result_rows(
    steps: int, wall_s: float, timers: Timers, raw: tuple[int, float, float]
) -> list[results.Row]:
    """The table's figures, machine-readable."""
    raw_ticks, raw_wall_s, raw_sim_s = raw
    other_s = wall_s - sum(timers.seconds.values())
    rows = [
        row("steps", steps, "steps"),
        row("wall time", wall_s, "s"),
        row("steps per second", steps / wall_s, "1/s"),
        row("raw physics ticks per second", raw_ticks / raw_wall_s, "1/s"),
        row(
            "episode sim s per wall s, against raw physics",
            timers.simulated_ns * 1e-9 / wall_s / (raw_sim_s / raw_wall_s),
            "ratio",
        ),
        row(
            "ticks coasted",
            timers.coasted_ticks / max(timers.ticks + timers.coasted_ticks, 1),
            "share",
        ),
    ]
    for bucket, seconds in [*timers.seconds.items(), ("other", other_s)]:
        rows.append(
            row(f"time share: {bucket}", seconds / wall_s, "share", what=TIMED_NAMES[bucket])
        )
    mind = mind_seconds(timers)
    rows.append(
        at_most("perception + policy, share of a step", mind / wall_s, POLICY_TARGET, "share")
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.simulation", description=__doc__)
    parser.add_argument("--steps", type=int, default=60, metavar="N", help="default: 60")
    parser.add_argument("--max-steps", type=int, metavar="N", help="cut each episode after N")
    parser.add_argument(
        "--raw-ticks", type=int, default=RAW_TICKS, metavar="N", help=f"default: {RAW_TICKS}"
    )
    results.add_option(parser)
    args = parser.parse_args(argv)
    for name in ("steps", "max_steps", "raw_ticks"):
        value = getattr(args, name)
        if value is not None and value <= 0:
            parser.error(f"--{name.replace('_', '-')} must be positive, got {value}")
    try:
        importlib.import_module("knotlog.recorder.episode")
    except ImportError as e:
        print(f"bench.simulation: recorder.episode is not importable ({e})", file=sys.stderr)
        return 1
    console = Console()
    timers = Timers()
    steps, wall_s = run_episodes(args.steps, timers, max_steps=args.max_steps)
    raw = (args.raw_ticks, *raw_physics(args.raw_ticks))
    console.print(report(steps, wall_s, timers, raw))
    if steps:
        projected = PROJECTED_STEPS * wall_s / steps
        console.print(f"{PROJECTED_STEPS} steps would take {projected:.0f} s")
    rows = result_rows(steps, wall_s, timers, raw)
    results.report("simulation", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
