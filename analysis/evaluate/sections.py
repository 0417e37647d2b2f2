"""The body of report.md, section by section."""

from __future__ import annotations

from knotlog.analysis.evaluate import failure_report
from knotlog.analysis.evaluate.captions import Captions
from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.method import method_lines
from knotlog.analysis.evaluate.paper import PROTOCOL_NAMES
from knotlog.analysis.evaluate.provenance import Provenance, provenance_lines
from knotlog.analysis.evaluate.summary import summary_lines
from knotlog.analysis.feature_kinds import title as _title
from knotlog.analysis.learn.solvers import LIBLINEAR, LIBSVM
from knotlog.schemas.labels import LABEL_FAILURE

FITTED_BY = {
    LIBSVM: "fitted by LIBSVM (exact C-SVC on a Gram matrix; see Method).",
    LIBLINEAR: "fitted by LIBLINEAR (the scalable path: dual coordinate descent, bias "
    "regularised; see Method).",
}


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f}%"


def body(
    result: Evaluation,
    figures: dict[str, str],
    table_1: list[str],
    *,
    provenance: Provenance,
) -> list[str]:
    captions = Captions()
    lines = [
        "# knotlog evaluation report",
        "",
        f"{result.n_steps} steps of {result.n_episodes} episodes; dataset hash "
        f"`{result.dataset_hash[:16]}`; seed {result.settings.seed}.",
        "",
        *summary_lines(result),
    ]
    if result.paper:
        lines += [
            "## Table 1, reproduced (the paper's protocol)",
            "",
            *captions.table(
                "Error rates; the last three columns are the paper's own figures (its 297 "
                "steps); " + FITTED_BY[result.solvers["paper_protocol"]]
            ),
            *table_1,
            "",
            *_same_at_every_c(result),
        ]
    lines += _nested(result, figures, captions)
    lines += failure_report.section(result, figures, captions)
    lines += _curves(result, figures, captions)
    lines += _classes(result, captions)
    lines += _features(result, captions)
    lines += method_lines(result)
    lines += provenance_lines(provenance, captions)
    return lines


def _same_at_every_c(result: Evaluation) -> list[str]:
    """Why a feature set's rows are the same at every C of a protocol, where the code
    found out (`knotlog.analysis.evaluate.paper`)."""
    lines = []
    for protocol in dict.fromkeys(row.protocol for row in result.paper):
        rows = [row for row in result.paper if row.protocol == protocol]
        if rows[0].hard_margin:
            names = " and ".join(_title(name) for name in rows[0].hard_margin)
            lines += [
                f"{names}: the {PROTOCOL_NAMES[protocol]} rows are the same at every C "
                f"because on every split the fit at C = {min(row.C for row in rows):g} "
                "leaves every dual coefficient below C, so no step is held at the bound: "
                "each fit is the hard-margin SVM of its (linearly separable) training part, "
                "which is the same at any larger C.",
                "",
            ]
    return lines


def _nested(result: Evaluation, figures: dict[str, str], captions: Captions) -> list[str]:
    if not result.nested:
        return []
    repeats = result.settings.outer_repeats
    lines = [
        "## Nested cross-validation",
        "",
        "This section, its controls and the curves below: " + FITTED_BY[result.solvers["nested"]],
        "",
        *captions.table(
            "Nested cross-validation: the error over the outer test parts, its 95 % "
            "interval, the max category on the same folds, and how many outer folds chose "
            "each C."
        ),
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
            *captions.table(
                "Label-permutation control (the nested pipeline on shuffled labels; it must "
                "come out near max category, else something leaks). Steps: those the "
                "control ran on."
            ),
            "| feature set | error, shuffled labels | max category, same folds | steps |",
            "|---|---|---|---|",
        ]
        for name, control in result.permutation.items():
            lines.append(
                f"| {_title(name)} | {_pct(control.error)} | {_pct(control.max_category)} "
                f"| {control.n_steps} |"
            )
        lines.append("")
    summed = (
        f"summed over the {repeats} outer repeats: each step is predicted once per repeat, "
        f"so a class counts {repeats} times its steps"
        if repeats > 1
        else "one outer repeat: each step predicted once"
    )
    lines += ["### Per class (nested cross-validation, out-of-fold predictions)", ""]
    for name, r in result.nested.items():
        lines += [
            *captions.table(
                f"{_title(name)}, per class. Predictions: out-of-fold predictions of the "
                f"class's steps, {summed}."
            ),
            "| class | precision | recall | predictions |",
            "|---|---|---|---|",
        ]
        for i, label in enumerate(r.classes):
            support = sum(r.confusion[i])
            lines.append(
                f"| {label} | {r.precision[label]:.2f} | {r.recall[label]:.2f} | {support} |"
            )
        lines += [
            "",
            *captions.figure(
                figures[f"confusion_{name}"],
                f"Confusion matrix of {_title(name)} (nested cross-validation): rows the true "
                f"label, columns the prediction; the counts are {summed}; the shade is the "
                "row's share.",
            ),
        ]
    return lines


def _curves(result: Evaluation, figures: dict[str, str], captions: Captions) -> list[str]:
    lines: list[str] = []
    s = result.settings
    if result.learning:
        lines += [
            "## Learning curve",
            "",
            *captions.figure(
                figures["learning"],
                f"Learning curve: mean test error over {s.curve_splits} stratified 80-20 "
                "splits against the training steps; the shaded band is plus or minus one "
                f"standard deviation of the error over those {s.curve_splits} splits; the "
                "grey line is the max category.",
            ),
        ]
        sizes = result.learning[0].x
        lines += [
            *captions.table("Learning curve: mean test error per training-set size."),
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
            *captions.figure(
                figures["semi"],
                f"Semi-supervised: mean test error over {s.semi_splits} stratified 80-20 "
                "splits against the share of training steps labelled; colour: the feature "
                "set, line style and marker: the method; the shaded band is plus or minus "
                f"one standard deviation of the error over those {s.semi_splits} splits.",
            ),
        ]
        shares = result.semi_supervised[0].x
        lines += [
            *captions.table("Semi-supervised: mean test error per labelled share and method."),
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


def _headed_table(
    captions: Captions, heading: str, caption: str, columns: tuple[str, ...]
) -> list[str]:
    """A section's heading, then its table's caption, header and separator."""
    header = "| " + " | ".join(columns) + " |"
    return [f"## {heading}", "", *captions.table(caption), header, "|" + "---|" * len(columns)]


def _classes(result: Evaluation, captions: Captions) -> list[str]:
    lines = _headed_table(
        captions,
        "Dataset",
        "Steps of each label in the dataset (each step counted once).",
        ("label", "steps", "share"),
    )
    for label, n in sorted(
        result.class_counts.items(), key=lambda kv: (kv[0] == LABEL_FAILURE, kv[0])
    ):
        lines.append(f"| {label} | {n} | {_pct(n / result.n_steps)} |")
    lines.append("")
    return lines


def _features(result: Evaluation, captions: Captions) -> list[str]:
    lines = _headed_table(
        captions,
        "Feature sets",
        "The feature sets: values per step and their parameters' hash.",
        ("feature set", "values", "parameters (hash)"),
    )
    for name, f in result.feature_params.items():
        lines.append(
            f"| {_title(name)} (`{name}`) | {f['n_features']} | `{f['params_hash'][:12]}` |"
        )
    lines.append("")
    return lines
