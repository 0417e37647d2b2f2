"""The report's method section: every choice, so a reader can redo the evaluation."""

from __future__ import annotations

from knotlog.analysis.evaluate.evaluation import Evaluation
from knotlog.analysis.evaluate.settings import PAPER_90_10_C, PAPER_LOOCV_C, PAPER_RUNS
from knotlog.analysis.learn.matrices import SPARSE_BELOW
from knotlog.analysis.learn.solvers import LIBLINEAR

SECTIONS = {
    "paper_protocol": "Table 1",
    "nested": "the nested cross-validation, its controls and curves",
}


def method_lines(result: Evaluation) -> list[str]:
    s = result.settings
    grid = ", ".join(f"{c:g}" for c in s.C_grid)
    lines = [
        "## Method",
        "",
        "- **Classifier.** LIBSVM's C-SVC (scikit-learn's `SVC`) with a linear kernel; "
        "multi-class one-versus-one with majority voting, as LIBSVM does it; LIBSVM's "
        "tolerance (1e-3) and shrinking.",
        *_solver_lines(result),
        "- **Scaling.** One factor per block of features sharing a unit (the TSC histogram "
        "of each gripper; the VFH histogram; the trajectory deltas in metres): each block is "
        "divided by its mean per-step L2 norm over the training part, so blocks weigh the "
        "same and C means the same for every feature set, while the bins of a histogram "
        "keep their relative sizes. Fitted inside every training part.",
        "- **Exact fast path** (LIBSVM only). With a linear kernel and one factor per "
        "block, the SVM sees a block only through its Gram matrix; each block wider than "
        "the number of steps is replaced by its coordinates in an orthonormal basis of its "
        "rows' span (from the Gram matrix's eigenvectors), which keeps every dot product and "
        "so every decision value (to float rounding). Labels are not used.",
        f"- **Paper protocol.** 90-10: {PAPER_RUNS} random (not stratified) splits, "
        f"test share 10 %, seed {s.seed}, the same splits for C in "
        f"{', '.join(f'{c:g}' for c in PAPER_90_10_C)} and every feature set; LOOCV for C "
        f"in {', '.join(f'{c:g}' for c in PAPER_LOOCV_C)}. Error = mean test error over the "
        "splits. Max category = always guessing the training part's most common label "
        "(ties: first in sorted order). C is fixed per row, as in the paper, so a row's "
        "best C is chosen on the splits it is scored on: the nested estimate below is not.",
        f"- **Nested cross-validation.** Outer: stratified {s.outer_folds}-fold, repeated "
        f"{s.outer_repeats} times (seed {s.seed}); inner: stratified {s.inner_folds}-fold "
        f"grid search over C in {{{grid}}} on each outer training part (ties: the smaller "
        "C), refit on the whole training part, scored on the outer test part. The 95 % "
        "interval is the corrected repeated k-fold t interval (Nadeau and Bengio 2003), "
        "which accounts for the overlap of training parts.",
        "- **Paired test.** TSC minus VFH error per outer fold, same folds, corrected "
        "repeated k-fold cv t-test, two-sided.",
        f"- **Permutation control.** {s.permutations} shuffles of the labels (their own "
        f"random stream from seed {s.seed}), each through the nested pipeline with one "
        f"outer repeat of {s.outer_folds} folds; on datasets of more than "
        f"{s.permutation_max_steps} steps, on a stratified random {s.permutation_max_steps} "
        "of them (a shuffled-label fit's cost grows faster than the square of the steps, "
        "its expected error does not change).",
        f"- **Learning curve.** {s.curve_splits} stratified 80-20 splits; the nested "
        "pipeline trained on stratified shares "
        f"{', '.join(f'{x:g}' for x in s.curve_train_shares)} of each training part.",
        f"- **Semi-supervised.** The same splits; stratified labelled shares "
        f"{', '.join(f'{x:g}' for x in s.labelled_shares)} of each training part (at least "
        "one step per class), the rest unlabelled. C fixed to the one the nested search "
        "chose most often (per feature set, below). `supervised`: the SVM on the labelled "
        f"steps only; `self_training`: scikit-learn's SelfTrainingClassifier around the same SVM, "
        f"adopting per round the {100 * s.self_training_share:g} % of the training part it is "
        f"surest of (softmax of the one-vs-one vote margins), at most "
        f"{s.self_training_rounds} rounds; `label_spreading`: "
        f"LabelSpreading over a {s.spreading_neighbours}-nearest-neighbour graph of the "
        "block-scaled features.",
    ]
    if result.semi_C:
        chosen = ", ".join(f"{k} {v:g}" for k, v in result.semi_C.items())
        lines.append(f"  C used: {chosen}.")
    lines.append("")
    return lines


def _solver_lines(result: Evaluation) -> list[str]:
    """Which solver fitted each table, and how LIBLINEAR's problem differs from LIBSVM's
    when it fitted any."""
    s = result.settings
    used = ", ".join(
        f"{SECTIONS[section]}: {'LIBLINEAR' if solver == LIBLINEAR else 'LIBSVM'}"
        for section, solver in result.solvers.items()
    )
    lines = [
        f"- **Solver.** `{s.solver}` (auto: LIBLINEAR from {s.liblinear_from_steps} steps on; "
        f"Table 1 keeps LIBSVM unless liblinear is asked for). Used here: {used}."
    ]
    if LIBLINEAR not in result.solvers.values():
        return lines
    linear = s.liblinear
    return [
        *lines,
        "- **The scalable path (LIBLINEAR) and how it differs from LIBSVM's.** The same "
        "primal problem, L2-regularised plain hinge loss (LIBLINEAR's dual solver for it, "
        f"not LinearSVC's default squared hinge; loss `{linear.loss}`) with the same C, "
        "block scaling, folds and grid, one binary SVM per pair of the training part's "
        "classes on those two classes' steps, LIBSVM's voting and ties (the first class). "
        "It differs in: (1) the bias is not free: LIBLINEAR appends a constant feature of "
        f"value {linear.intercept_scaling:g} x the root mean square step norm (the square "
        "root of the feature set's width, after block scaling) and regularises its weight "
        "with the others; (2) the solver is dual coordinate descent on the features as "
        f"computed (a CSR matrix when fewer than {100 * SPARSE_BELOW:g} % of the values are "
        "non-zero, as for the shape contexts), visiting the steps in an order seeded "
        f"{linear.random_state}, with no Gram matrix, so no span coordinates; (3) it stops "
        f"when the projected gradient's largest violation is below {linear.tol:g} (LIBSVM: "
        f"the KKT violation below 1e-3) or after {linear.max_iter} passes over a pair's "
        "steps, whichever comes first (LIBSVM has no pass limit): a pair stopped by the "
        "limit is an approximate solution; (4) the grid search is scikit-learn's "
        "GridSearchCV (scaling refitted for each C, the same factors).",
    ]
