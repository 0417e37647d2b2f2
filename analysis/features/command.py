"""`knotlog features`, run: compute every indexed step's features into the index's
`features` table, skipping those already there with the same parameters and episode
content. Its arguments and its `Command` are in `knotlog.analysis.commands` (light imports)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from knotlog.core.errors import KnotlogError
from knotlog.core.progress import CountProgress


def run_features(args: argparse.Namespace) -> int:
    import duckdb

    from knotlog.analysis import feature_kinds
    from knotlog.analysis.features import store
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
    con = store.open_index(db_path)
    try:
        tasks, n_steps = store.plan(con, db_path, {k: h for k, (h, _) in params.items()})
        todo = sum(len(t.steps) for t in tasks)
        computed = {k: 0 for k in kinds}
        with CountProgress(todo, label="features", unit="steps", mode=args.progress) as bar:
            for result in store.compute_all(tasks, estimators, args.workers):
                try:
                    store.write(con, store.result_rows([result], params))
                except duckdb.Error as e:  # a full disk: the episodes written so far stay
                    raise database.write_failed(db_path, e) from e
                for _, kind, _ in result.rows:
                    computed[kind] += 1
                bar.advance(len({step for step, _, _ in result.rows}))
            elapsed = bar.elapsed_s
        (n_rows,) = con.execute("SELECT count(*) FROM features").fetchone() or (0,)
    finally:
        con.close()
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
    ]
    print("\n".join(lines), flush=True)
    return 0
