"""What the guard costs a step: `python -m bench.guard [--episodes N] [--candidates K,K]`.

Runs the default episodes (default noise, seeds from 0) with a guarded policy for each K
and each model, and times, in the same run, the guard's own work against the step's
simulation: the guard draws K - 1 plans more than the scripted robot (its first candidate
is the robot's own plan, timed as simulation), computes each candidate's features with
the model's transformer and scores them with the SVM; simulation is the rest of the
step (looking: rendering and the cloud, perception, the robot's own plan, physics, the
judge). Times are exclusive (`bench.simulation.Timers`) and summed over the steps.
Target: at K = 8, the guard costs at most 10 % of the step's simulation time.

The model is `--model FILE` (a `knotlog train` file), or for each of `--kinds` a model
of this knotlog's default transformer parameters with random weights
(`bench.synthetic_models`): scoring costs the same whatever the weights, though the
episodes the guard's choices lead to differ. Writes bench/results/guard.json.
`--max-steps` shrinks it for the smoke test (tests/test_bench_smoke.py).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console

from bench import results
from bench.results import at_most, row
from bench.simulation import Timers
from bench.synthetic_models import synthetic_model
from bench.table import figures
from knotlog.analysis import feature_kinds
from knotlog.analysis.model import modelfile
from knotlog.core.errors import KnotlogError
from knotlog.guard.opener import open_guard
from knotlog.guard.scorer import ModelScorer
from knotlog.recorder import episode
from knotlog.recorder.environment import Environment
from knotlog.recorder.guard import GuardedPolicy
from knotlog.recorder.guard_options import GuardRequest
from knotlog.recorder.policy import ScriptedPolicy
from knotlog.recorder.primitives import SEQUENCE, Primitive
from knotlog.recorder.settings import EpisodeSettings

SIMULATION, DRAWING, FEATURES, SVM = "simulation", "guard: drawing", "features", "SVM"
GUARD = (DRAWING, FEATURES, SVM)
Method = Callable[..., object]
TARGET_K, TARGET = 8, 0.10  # guard seconds / simulation seconds, per step
# (bucket, owner, method): the step's simulation, and the guard's work around its scorer.
TIMED = (
    *((SIMULATION, Environment, m) for m in ("look", "follow_standing_end", "rope_state")),
    (SIMULATION, Environment, "execute"),
    (SIMULATION, ScriptedPolicy, "act"),  # perception, memory, choice (less the guard's)
    (SIMULATION, ScriptedPolicy, "learn"),
    (SIMULATION, Primitive, "judge"),
    (DRAWING, GuardedPolicy, "plan_step"),  # drawing the variations, choosing
    (DRAWING, GuardedPolicy, "draw_candidates"),
    (FEATURES, ModelScorer, "features"),
    (SVM, ModelScorer, "score"),  # less the features
)


@dataclass
class Measured:
    """One model at one K: exclusive seconds per bucket, steps, and candidates."""

    timers: Timers = field(default_factory=lambda: Timers((SIMULATION, *GUARD)))
    steps: int = 0
    extra_plans: int = 0  # candidates planned beyond the robot's own
    scored: int = 0  # candidates featurised and scored
    load: float = 0.0  # 1-minute load average at the start

    def guard_s(self) -> float:
        return sum(self.timers.seconds[b] for b in GUARD)


@contextlib.contextmanager
def instrumented(m: Measured) -> Iterator[None]:
    """Time TIMED, and each primitive's `plan`: a step's first plan is the robot's own
    (simulation), the others the guard's; undo on exit."""
    timers, undo = m.timers, []
    try:
        for bucket, owner, name in TIMED:
            undo.append((owner, name, owner.__dict__[name]))
            setattr(owner, name, timers.wrap(bucket, owner.__dict__[name]))
        first = [True]
        timed_draw: Method = GuardedPolicy.draw_candidates

        def draw(self: GuardedPolicy, *args: Any) -> object:
            first[0] = True
            return timed_draw(self, *args)

        GuardedPolicy.draw_candidates = draw  # type: ignore[assignment,method-assign]
        for cls in {type(p) for p in SEQUENCE}:
            own, extra = timers.wrap(SIMULATION, cls.plan), timers.wrap(DRAWING, cls.plan)

            def plan(
                self: Primitive, *args: Any, own: Method = own, extra: Method = extra
            ) -> object:
                chosen, first[0] = (own if first[0] else extra), False
                m.extra_plans += chosen is extra
                return chosen(self, *args)

            undo.append((cls, "plan", cls.plan))
            cls.plan = plan  # type: ignore[assignment,method-assign]
        timed_features: Method = ModelScorer.features

        def features(self: ModelScorer, points: object, plans: list[object]) -> object:
            m.scored += len(plans)
            return timed_features(self, points, plans)

        ModelScorer.features = features  # type: ignore[assignment,method-assign]
        yield
    finally:
        for owner, name, original in reversed(undo):
            setattr(owner, name, original)


def measure(model: Path, k: int, *, episodes: int, max_steps: int | None) -> Measured:
    """The default episodes from seed 0, guarded by `model` with K = `k` candidates."""
    spec = open_guard(GuardRequest(model, k, None))  # never gives up: the robot's episodes
    settings = EpisodeSettings() if max_steps is None else EpisodeSettings(max_steps=max_steps)
    m = Measured(load=os.getloadavg()[0])
    with instrumented(m):
        for _, records in episode.iter_episodes(
            0, settings, steps=None, episodes=episodes, guard=spec
        ):
            m.steps += sum(1 for _ in records)
    return m


def rows_of(label: str, model: str, by_k: dict[int, Measured]) -> list[results.Row]:
    """Per K the seconds a step and the overhead; per candidate what the guard's work costs."""
    out = []
    for n, (k, m) in enumerate(by_k.items()):
        s = m.timers.seconds
        ms = {b: s[b] / max(m.steps, 1) * 1e3 for b in s}
        what = (
            f"{m.steps} steps; a step: simulation {ms[SIMULATION] / 1e3:.2f} s, guard "
            f"{m.guard_s() / max(m.steps, 1) * 1e3:.0f} ms (drawing {ms[DRAWING]:.0f}, "
            f"features {ms[FEATURES]:.0f}, SVM {ms[SVM]:.0f} ms); load {m.load:.1f} at the start"
        )
        what = f"{model}; {what}" if n == 0 else what
        quantity = f"{label}, K={k}: guard / simulation time per step"
        share = m.guard_s() / s[SIMULATION] if s[SIMULATION] > 0 else 0.0
        out.append(
            at_most(quantity, share, TARGET, "share", what=what)
            if k == TARGET_K
            else row(quantity, share, "share", what=what)
        )
    per: dict[str, tuple[str, int]] = {
        "drawing per extra candidate": (DRAWING, sum(m.extra_plans for m in by_k.values())),
        "features per candidate": (FEATURES, sum(m.scored for m in by_k.values())),
        "SVM scoring per candidate": (SVM, sum(m.scored for m in by_k.values())),
    }
    for name, (bucket, n) in per.items():
        seconds = sum(m.timers.seconds[bucket] for m in by_k.values())
        out.append(row(f"{label}: {name}", seconds / max(n, 1) * 1e3, "ms", what=f"{n} of them"))
    return out


def models(args: argparse.Namespace, scratch: Path) -> Iterator[tuple[str, str, Path]]:
    """(label, description, file) of each model to measure."""
    if args.model is not None:
        kind = modelfile.from_bytes(args.model.read_bytes(), str(args.model)).kind
        yield kind, f"model {args.model}", args.model
        return
    for kind in args.kinds.split(","):
        path = scratch / f"{kind}.knotlog-model"
        path.write_bytes(modelfile.to_bytes(synthetic_model(kind)))
        yield kind, f"{kind} model of random weights, default parameters", path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.guard", description=__doc__)
    parser.add_argument("--episodes", type=int, default=6, metavar="N", help="default: 6")
    parser.add_argument("--candidates", default="1,2,4,8", metavar="K,K,...")
    parser.add_argument("--kinds", default="tsc", metavar="KIND,...", help="models of these")
    parser.add_argument("--model", type=Path, metavar="FILE", help="this model, not --kinds'")
    parser.add_argument("--max-steps", type=int, metavar="N", help="cut each episode after N")
    results.add_option(parser)
    args = parser.parse_args(argv)
    try:
        ks = [int(k) for k in args.candidates.split(",")]
    except ValueError:
        parser.error(f"--candidates takes numbers, got {args.candidates!r}")
    sizes = [("episodes", args.episodes), ("max-steps", args.max_steps)]
    for name, value in [*sizes, *(("candidates", k) for k in ks)]:
        if value is not None and value <= 0:
            parser.error(f"--{name} must be positive, got {value}")
    unknown = set(args.kinds.split(",")) - set(feature_kinds.names())
    if unknown:
        parser.error(f"--kinds: no kind {', '.join(sorted(unknown))} ({feature_kinds.names()})")
    if args.model is not None:
        args.kinds = None  # the model's kind; not on the command line
    rows: list[results.Row] = []
    console = Console()
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for label, description, path in models(args, Path(scratch)):
                by_k = {}
                for k in ks:
                    by_k[k] = measure(path, k, episodes=args.episodes, max_steps=args.max_steps)
                    print(f"{label}, K={k}: {by_k[k].steps} steps", flush=True)
                found = rows_of(label, description, by_k)
                table = figures(f"guard overhead per step: {description}")
                for r in found:
                    value = f"{r['value']:.1%}" if r["unit"] == "share" else f"{r['value']:.2f} ms"
                    note = " ".join(filter(None, (r.get("target"), r["what"])))
                    table.add_row(r["quantity"], value, note)
                console.print(table)
                rows += found
    except (KnotlogError, OSError) as e:
        print(f"bench.guard: {e}", file=sys.stderr)
        return 1
    results.report("guard", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
