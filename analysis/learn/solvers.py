"""Which solver trains the SVMs, by name: LIBSVM's exact C-SVC on a Gram matrix (the
paper's, `knotlog.analysis.learn.svm`), or LIBLINEAR's dual coordinate descent, whose cost
grows linearly in the steps (`knotlog.analysis.learn.linear`); `auto` picks by the number
of steps. Light: the commands' parsers import it."""

from __future__ import annotations

from dataclasses import dataclass

LIBSVM = "libsvm"
LIBLINEAR = "liblinear"
AUTO = "auto"
SOLVERS = (AUTO, LIBSVM, LIBLINEAR)
# From this many steps on, `auto` is LIBLINEAR. Measured on stratified subsets of the
# 1,500-step study (nested TSC + VFH, one worker, bench/evaluate_scaling.py): LIBLINEAR
# took 2.2 times LIBSVM's time at 300 steps, 2.3 times at 750, 0.77 times at 1,500 (0.34
# in a second run); the crossover lies between 750 and 1,500. 1,000 keeps the exact path
# for datasets of the paper's size, LIBLINEAR where it is cheaper and its memory linear.
LIBLINEAR_FROM_STEPS = 1000


@dataclass(frozen=True)
class LinearSettings:
    """LIBLINEAR's parameters, as the report states them. `intercept_scaling`: the value
    of LIBLINEAR's constant bias feature, as a multiple of the root mean square step norm
    after block scaling (the square root of the features' count: each block is scaled to
    unit RMS per feature), so the bias weighs like one more typical step direction."""

    loss: str = "hinge"  # LIBSVM's C-SVC loss, not LinearSVC's default squared hinge
    # On the projected gradient's largest violation: LIBLINEAR's own default for its dual
    # solvers (LIBSVM's 1e-3 takes about 4 times the passes on TSC, for nested errors
    # within a point of these on the default dataset).
    tol: float = 0.1
    # Passes over a pair's steps at most, so that a fit costs at most max_iter x its
    # non-zero values: linear in the steps. TSC converges in fewer (about 80 on 300
    # steps); VFH's overlapping classes at C >= 0.1 would take thousands, for nested
    # errors within half a point of these on the default dataset.
    max_iter: int = 100
    intercept_scaling: float = 1.0  # x the root mean square step norm (see above)
    random_state: int = 0  # the order coordinate descent visits the steps in


def resolve(solver: str, n_steps: int, *, liblinear_from_steps: int) -> str:
    """The solver `solver` means on `n_steps` steps: `auto` is LIBLINEAR from
    `liblinear_from_steps` steps on, LIBSVM below."""
    if solver != AUTO:
        return solver
    return LIBLINEAR if n_steps >= liblinear_from_steps else LIBSVM
