"""The body of report.md, section by section."""

from __future__ import annotations

from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.method import method_lines
from knotlog.analysis.feature_kinds import title as _title
from knotlog.analysis.learn.solvers import LIBLINEAR, LIBSVM

FITTED_BY = {
    LIBSVM: "fitted by LIBSVM (exact C-SVC on a Gram matrix; see Method).",
    LIBLINEAR: "fitted by LIBLINEAR (the scalable path: dual coordinate descent, bias "
    "regularised; see Method).",
}


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f}%"


def body(result: Evaluation, figures: dict[str, str], table_1: list[str]) -> list[str]:
    lines = [
        "# knotlog evaluation report",
        "",
        f"{result.n_steps} steps of {result.n_episodes} episodes; dataset hash "
        f"`{result.dataset_hash[:16]}`; seed {result.settings.seed}.",
        "",
    ]
    if result.paper:
        lines += [
            "## Table 1, reproduced (the paper's protocol)",
            "",
            "Error rates; the last three columns are the paper's own figures (its 297 steps); "
            + FITTED_BY[result.solvers["paper_protocol"]],
            "",
            *table_1,
            "",
        ]
    lines += _nested(result, figures)
    lines += _curves(result, figures)
    lines += _classes(result)
    lines += _features(result)
    lines += method_lines(result)
    return lines


def _nested(result: Evaluation, figures: dict[str, str]) -> list[str]:
    if not result.nested:
        return []
    lines = [
        "## Nested cross-validation",
        "",
        "This section, its controls and the curves below: " + FITTED_BY[result.solvers["nested"]],
        "",
        "| feature set | error | 95% interval | max category | C chosen (outer folds) |",
        "|---|---|---|---|---|",
    ]
    for name, r in result.nested.items():
        chosen = ", ".join(f"{c}: {n}" for c, n in r.chosen_C.items())
        lines.append(
            f"| {_title(name)} | {_pct(r.error)} | {_pct(r.ci_low)} to {_pct(r.ci_high)} "
            f"| {_pct(r.max_category)} | {chosen} |"
        )
    lines.append("")
    for p in result.paired:
        verdict = "significant" if p.p_value < 0.05 else "not significant"
        lines += [
            f"**Paired comparison, {_title(p.a)} vs {_title(p.b)}** ({p.test}, "
            f"{p.n_folds} outer folds): error difference {100 * p.mean_difference:+.1f} "
            f"points, 95% interval {100 * p.ci_low:+.1f} to {100 * p.ci_high:+.1f}, "
            f"t = {p.t:.2f}, p = {p.p_value:.3g} ({verdict} at 5 %).",
            "",
        ]
    if result.permutation:
        lines += [
            "**Label-permutation control** (the nested pipeline on shuffled labels; it must "
            "come out near max category, else something leaks):",
            "",
            "| feature set | error, shuffled labels | max category, same folds | steps |",
            "|---|---|---|---|",
        ]
        for name, control in result.permutation.items():
            lines.append(
                f"| {_title(name)} | {_pct(control.error)} | {_pct(control.max_category)} "
                f"| {control.n_steps} |"
            )
        lines.append("")
    lines += ["### Per class (nested cross-validation, out-of-fold predictions)", ""]
    for name, r in result.nested.items():
        lines += [
            f"**{_title(name)}**",
            "",
            "| class | precision | recall | steps |",
            "|---|---|---|---|",
        ]
        for i, label in enumerate(r.classes):
            support = sum(r.confusion[i])
            lines.append(
                f"| {label} | {r.precision[label]:.2f} | {r.recall[label]:.2f} | {support} |"
            )
        lines += ["", f"![confusion matrix, {name}]({figures[f'confusion_{name}']})", ""]
    return lines


def _curves(result: Evaluation, figures: dict[str, str]) -> list[str]:
    lines: list[str] = []
    if result.learning:
        lines += ["## Learning curve", "", f"![learning curve]({figures['learning']})", ""]
        sizes = result.learning[0].x
        lines += [
            "| feature set | " + " | ".join(f"{int(x)} steps" for x in sizes) + " |",
            "|---|" + "---|" * len(sizes),
        ]
        for c in result.learning:
            lines.append(
                f"| {_title(c.feature_set)} | " + " | ".join(_pct(e) for e in c.error) + " |"
            )
        lines.append("")
    if result.semi_supervised:
        lines += [
            "## Semi-supervised (section 4 of the paper)",
            "",
            f"![semi-supervised]({figures['semi']})",
            "",
        ]
        shares = result.semi_supervised[0].x
        lines += [
            "| feature set | method | "
            + " | ".join(f"{100 * x:g}% labelled" for x in shares)
            + " |",
            "|---|---|" + "---|" * len(shares),
        ]
        for c in result.semi_supervised:
            cells = " | ".join(_pct(e) for e in c.error)
            lines.append(f"| {_title(c.feature_set)} | {c.method} | {cells} |")
        lines.append("")
    return lines


def _classes(result: Evaluation) -> list[str]:
    lines = ["## Dataset", "", "| label | steps | share |", "|---|---|---|"]
    for label, n in sorted(result.class_counts.items(), key=lambda kv: (kv[0] == "failure", kv[0])):
        lines.append(f"| {label} | {n} | {_pct(n / result.n_steps)} |")
    lines.append("")
    return lines


def _features(result: Evaluation) -> list[str]:
    lines = ["## Feature sets", "", "| feature set | values | parameters (hash) |", "|---|---|---|"]
    for name, f in result.feature_params.items():
        lines.append(
            f"| {_title(name)} (`{name}`) | {f['n_features']} | `{f['params_hash'][:12]}` |"
        )
    lines.append("")
    return lines
