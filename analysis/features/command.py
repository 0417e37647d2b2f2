"""`knotlog features`, run: compute every indexed step's features into the index's
`features` table, skipping those already there with the same parameters and episode
content. Its arguments and its `Command` are in `analysis.commands` (light imports)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from recorder.exceptions import KnotlogError
from recorder.progress import ProgressMode


class _Progress:
    """Steps done and steps/s on stderr, when it is a terminal (or forced)."""

    def __init__(self, total: int, mode: ProgressMode) -> None:
        self.total, self.done = total, 0
        self._started = time.perf_counter()
        self._forced = mode == "always"
        self._enabled = self._forced or (mode == "auto" and sys.stderr.isatty())
        self._progress: Any = None
        self._task: Any = None

    def __enter__(self) -> _Progress:
        if self._enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

            self._progress = Progress(
                TextColumn("features"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("steps · {task.fields[rate]}"),
                console=Console(file=sys.stderr, force_terminal=True if self._forced else None),
                transient=True,
                redirect_stderr=True,
                redirect_stdout=False,
            )
            self._progress.start()
            self._task = self._progress.add_task("", total=self.total, rate=self.rate())
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    @property
    def elapsed_s(self) -> float:
        return max(time.perf_counter() - self._started, 1e-9)

    def rate(self) -> str:
        return f"{self.done / self.elapsed_s:.1f} steps/s"

    def advance(self, steps: int) -> None:
        self.done += steps
        if self._progress is not None:
            self._progress.update(self._task, completed=self.done, rate=self.rate())


def run_features(args: argparse.Namespace) -> int:
    from analysis.features import store

    kinds: list[str] = args.kind
    overrides: dict[str, dict[str, Any]] = {}
    for kind, name, value in args.param:
        if kind not in kinds:
            raise KnotlogError(f"--param {kind}.{name}: {kind} is not among --kind")
        overrides.setdefault(kind, {})[name] = value
    estimators = store.make_estimators(kinds, overrides)
    params = {k: (store.params_hash(k, e), store.params_json(e)) for k, e in estimators.items()}
    db_path: Path = args.db
    con = store.open_index(db_path)
    try:
        tasks, n_steps = store.plan(con, db_path, {k: h for k, (h, _) in params.items()})
        todo = sum(len(t.steps) for t in tasks)
        computed = {k: 0 for k in kinds}
        with _Progress(todo, args.progress) as bar:
            for result in store.compute_all(tasks, estimators, args.workers):
                store.write(con, store.result_rows([result], params))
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
