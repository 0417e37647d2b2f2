"""`knotlog evaluate`, run: load the dataset, evaluate, write the report and the
`evaluations` rows, print Table 1 and the nested estimates."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from knotlog.analysis import feature_kinds
from knotlog.analysis.evaluate import report, table
from knotlog.analysis.evaluate.evaluation import evaluate
from knotlog.analysis.evaluate.settings import EvaluationSettings
from knotlog.analysis.learn import dataset
from knotlog.core import cluster
from knotlog.core.progress import Status


def run_evaluate(args: argparse.Namespace, *, waiting: Status) -> int:
    """Evaluate and report; `waiting` (shown while the features load) ends before the bar."""
    settings = EvaluationSettings(
        feature_sets=tuple(args.features),
        protocol=args.protocol,
        seed=args.seed,
        workers=args.workers or 1,
        outer_repeats=args.repeats,
        permutations=args.permutations,
        solver=args.solver,
    )
    db_path: Path = args.db
    if args.ray is not None:  # `--workers` beside `--ray ADDRESS`: refused before loading
        cluster.instance_cpus(args.ray, workers=args.workers)
    started = time.perf_counter()
    data = dataset.load(db_path, settings.feature_sets)
    waiting.stop()
    if args.ray is None:
        result = evaluate(data, settings, progress=args.progress)
    else:
        with cluster.ray_session(
            args.ray, local_cpus=args.workers, progress=args.progress
        ) as session:
            result = evaluate(data, settings, progress=args.progress, ray=session)
    out_dir: Path = args.out or db_path.parent / "report"
    with Status(args.progress, f"evaluate: writing the report into {out_dir}"):
        md_path, json_path = report.write(result, out_dir, command=args.command_line)
        n_rows = table.write(result, db_path)
    lines = [f"{result.n_steps} steps, {result.n_episodes} episodes, seed {settings.seed}", ""]
    if result.paper:
        lines += ["Table 1 (error rates; the paper's own figures on the right)", ""]
        lines += report.table_1(result, with_paper=True) + [""]
    if result.nested:
        lines.append("Nested cross-validation (error, 95% interval; max category, same folds)")
        for name, r in result.nested.items():
            lines.append(
                f"  {feature_kinds.title(name):<26} {100 * r.error:5.1f}%  "
                f"[{100 * r.ci_low:.1f}, {100 * r.ci_high:.1f}]  "
                f"shuffled labels {100 * result.permutation[name].error:.1f}%  "
                f"(max category {100 * r.max_category:.1f}%)"
            )
        for p in result.paired:
            lines.append(
                f"  {p.a} - {p.b}: {100 * p.mean_difference:+.1f} points, p = {p.p_value:.3g}"
            )
        lines.append("")
    lines += [
        f"report      {md_path}",
        f"html        {md_path.with_suffix('.html')}",
        f"json        {json_path}",
        f"index       {db_path}: {n_rows} evaluations rows",
        f"time        {time.perf_counter() - started:.1f} s ("
        + ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items())
        + ")",
    ]
    print("\n".join(lines), flush=True)
    return 0
