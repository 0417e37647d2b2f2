"""The five lines report.md opens with: the best feature set and its nested error, the
paired test, failure detection, the permutation control's verdict, and the dataset. Made
from the `Evaluation`, so they say what its tables say."""

from __future__ import annotations

from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.failure_detection import FeatureSetDetection
from knotlog.analysis.feature_kinds import title
from knotlog.schemas.labels import LABEL_FAILURE as FAILURE


def summary_lines(result: Evaluation) -> list[str]:
    """The report's summary: a heading and five bullet lines, then a blank line."""
    return [
        "## Summary",
        "",
        f"- **Best feature set:** {_best(result)}",
        f"- **Paired test:** {_paired(result)}",
        f"- **Failure detection:** {_failures(result)}",
        f"- **Permutation control:** {_permutation(result)}",
        f"- **Data:** {_data(result)}",
        "",
    ]


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f}%"


def _best(result: Evaluation) -> str:
    if not result.nested:
        if not result.paper:
            return "nothing evaluated."
        row, name = min(
            ((row, name) for row in result.paper for name in row.errors),
            key=lambda pair: pair[0].errors[pair[1]],
        )
        return (
            f"{title(name)}, {_pct(row.errors[name])} error at its best Table 1 row "
            f"({row.protocol}, C = {row.C:g}; C picked on the splits it is scored on); "
            "no nested estimate (--protocol paper)."
        )
    name = min(result.nested, key=lambda n: result.nested[n].error)
    r = result.nested[name]
    return (
        f"{title(name)}, nested error {_pct(r.error)} (95% interval {_pct(r.ci_low)} to "
        f"{_pct(r.ci_high)}; max category {_pct(r.max_category)})."
    )


def _paired(result: Evaluation) -> str:
    if not result.paired:
        return "none (it compares TSC with VFH; this run does not have both nested)."
    return " ".join(
        f"{title(p.a)} minus {title(p.b)}: {100 * p.mean_difference:+.1f} points (95% "
        f"interval {100 * p.ci_low:+.1f} to {100 * p.ci_high:+.1f}), p = {p.p_value:.3g}, "
        f"{'significant' if p.p_value < 0.05 else 'not significant'} at 5 %."
        for p in result.paired
    )


def _failures(result: Evaluation) -> str:
    if result.failure_detection:
        return " ".join(_detected(d) for d in result.failure_detection.values())
    recalls = [
        f"{title(name)} {r.recall[FAILURE]:.2f}"
        for name, r in result.nested.items()
        if FAILURE in r.recall
    ]
    if not recalls:
        return "no failure steps in the nested cross-validation."
    return (
        "failure recall (share of failure steps predicted failure, nested out-of-fold): "
        + ", ".join(recalls)
        + "."
    )


def _detected(d: FeatureSetDetection) -> str:
    """One feature set's failure detection: over all primitives, and the primitives whose
    failures it flags at precision 0.8 (out-of-fold, pooled over the repeats)."""
    auroc = "-" if d.all.auroc is None else f"{d.all.auroc:.2f}"
    caught = [
        f"{primitive} {v.recall_at_precision_80:.2f}"
        for primitive, v in d.by_attempted.items()
        if v.recall_at_precision_80 > 0
    ]
    which = ", ".join(caught) if caught else "none"
    return (
        f"{title(d.feature_set)}: AUROC {auroc} and recall {d.all.recall_at_precision_80:.2f} "
        f"at precision 0.8 over all primitives; primitives whose failures it flags at "
        f"precision 0.8 (recall): {which}."
    )


def _permutation(result: Evaluation) -> str:
    if not result.permutation:
        return "not run (--protocol paper)."
    verdicts = []
    for name, control in result.permutation.items():
        nested = result.nested[name]
        beats = "beats" if nested.ci_high < control.error else "does not beat"
        verdicts.append(
            f"{title(name)} {beats} shuffled labels ({_pct(nested.ci_high)} upper bound "
            f"against {_pct(control.error)})"
        )
    return "; ".join(verdicts) + "."


def _data(result: Evaluation) -> str:
    failures = result.class_counts.get(FAILURE, 0)
    return (
        f"{result.n_steps} steps of {result.n_episodes} episodes, {failures} of them "
        f"failures ({_pct(failures / result.n_steps)}); seed {result.settings.seed}; "
        "provenance at the end."
    )
