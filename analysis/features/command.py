"""`knotlog features`, run: compute every indexed step's features into the index's
`features` table, skipping those already there with the same parameters and episode
content, by local processes or Ray tasks. Its arguments and its `Command` are in
`knotlog.analysis.commands` (light imports)."""

from __future__ import annotations

import argparse
import time
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

from knotlog.core import cluster
from knotlog.core.errors import KnotlogError
from knotlog.core.progress import CountProgress, Status

if TYPE_CHECKING:
    from knotlog.analysis.features.on_ray import RayRun


def run_features(args: argparse.Namespace, *, waiting: Status) -> int:
    """Compute and write the features; `waiting` (shown while planning) ends before the bar."""
    import duckdb

    from knotlog.analysis import feature_kinds
    from knotlog.analysis.features import on_ray, store
    from knotlog.analysis.index import database

    kinds: list[str] = args.kind
    overrides: dict[str, dict[str, Any]] = {}
    for kind, name, value in args.param:
        if kind not in kinds:
            raise KnotlogError(f"--param {kind}.{name}: {kind} is not among --kind")
        overrides.setdefault(kind, {})[name] = value
    estimators = feature_kinds.make_estimators(kinds, overrides)
    params = {
        k: (feature_kinds.estimator_hash(k, e), feature_kinds.params_json(e))
        for k, e in estimators.items()
    }
    db_path: Path = args.db
    with ExitStack() as stack:
        # Connected before the index is opened: a cluster out of reach leaves it untouched.
        ray_run = _ray_session(args, stack)
        con = store.open_index(db_path)
        stack.callback(con.close)
        tasks, n_steps = store.plan(con, db_path, {k: h for k, (h, _) in params.items()})
        waiting.stop()
        todo = sum(len(t.steps) for t in tasks)
        computed = {k: 0 for k in kinds}
        with CountProgress(todo, label="features", unit="steps", mode=args.progress) as bar:
            if ray_run is None:
                results = store.compute_all(tasks, estimators, args.workers or 1)
            else:  # the bar counts steps as tasks finish, anywhere in the cluster
                results = on_ray.compute_all(ray_run, tasks, params, done=bar.advance)
            for result in results:
                try:
                    store.write(con, store.result_rows([result], params))
                except duckdb.Error as e:  # a full disk: the episodes written so far stay
                    raise database.write_failed(db_path, e) from e
                for _, kind, _ in result.rows:
                    computed[kind] += 1
                if ray_run is None:
                    bar.advance(len({step for step, _, _ in result.rows}))
            elapsed = bar.elapsed_s
        (n_rows,) = con.execute("SELECT count(*) FROM features").fetchone() or (0,)
    total = sum(computed.values())
    per_kind = ", ".join(f"{k} {n}" for k, n in computed.items())
    rate = f"{todo / elapsed:.2f}" if todo else "-"
    lines = [
        f"steps      {n_steps}",
        f"kinds      {','.join(kinds)}",
        f"computed   {total} ({per_kind})",
        f"unchanged  {n_steps * len(kinds) - total}",
        f"features   {db_path}: {n_rows} rows",
        f"steps/s    {rate}",
        *(ray_run.lines() if ray_run is not None else []),
    ]
    print("\n".join(lines), flush=True)
    return 0


def _ray_session(args: argparse.Namespace, stack: ExitStack) -> RayRun | None:
    """The Ray session of `--ray` (closed with `stack`), timed; None without `--ray`."""
    if args.ray is None:
        return None
    from knotlog.analysis.features.on_ray import RayRun

    start = time.perf_counter()
    session = stack.enter_context(cluster.ray_session(args.ray, local_cpus=args.workers))
    return RayRun(session, time.perf_counter() - start)
