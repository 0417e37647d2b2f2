"""What an evaluation does, in one place: the paper's constants and knotlog's choices.
Every field goes into the report and the `evaluations` table, so a run can be redone."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from knotlog.analysis import feature_kinds
from knotlog.analysis.learn import solvers
from knotlog.analysis.learn.solvers import LinearSettings

PROTOCOLS = ("paper", "nested", "all")

# Section 3 of the paper.
PAPER_RUNS = 20
PAPER_TEST_SHARE = 0.1
PAPER_90_10_C = (0.1, 0.01, 0.001)
PAPER_LOOCV_C = (1.0, 0.01)
# Table 1 of the paper, error rates in %: (protocol, C) -> (max category, VFH, TSC).
PAPER_TABLE_1: dict[tuple[str, float], tuple[float, float, float]] = {
    ("90-10", 0.1): (68.4, 24.6, 24.6),
    ("90-10", 0.01): (68.4, 18.6, 17.5),
    ("90-10", 0.001): (68.4, 20.8, 20.0),
    ("loocv", 1.0): (68.4, 25.6, 25.5),
    ("loocv", 0.01): (68.4, 18.8, 18.8),
}

# What `knotlog train` and `knotlog evaluate` accept; outside these a run means nothing
# or does not end. C: the grid's span and a decade either side (LIBSVM's solver slows as
# C grows, near a hard margin on overlapping classes: 208 s at C = 100 on 600 noisy steps).
C_RANGE = (1e-7, 1e3)
MAX_SEED = 2**32 - 1  # scikit-learn's random_state (numpy's legacy seeding) takes no more
MAX_REPEATS = 100  # outer repeats of the nested cross-validation, 5 fits of the grid each
MAX_PERMUTATIONS = 100  # each is one more outer repeat
MAX_WORKERS = 256  # processes; results do not depend on them


@dataclass(frozen=True)
class EvaluationSettings:
    feature_sets: tuple[str, ...] = field(default_factory=feature_kinds.names)  # every kind
    protocol: str = "all"
    seed: int = 0
    workers: int = 1
    # Nested cross-validation: C is chosen by stratified k-fold inside each outer
    # training part; the outer stratified k-fold is repeated with fresh shuffles.
    outer_folds: int = 5
    outer_repeats: int = 4
    inner_folds: int = 5
    C_grid: tuple[float, ...] = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
    fallback_C: float = 0.01  # the paper's best, where a training part is too small to search
    permutations: int = 2  # label shuffles for the control, one outer repeat each
    permutation_max_steps: int = 600  # larger datasets: the control on a stratified subset
    curve_sets: tuple[str, ...] = ("tsc", "vfh")  # feature sets the curves are drawn for
    curve_splits: int = 6  # stratified 80-20 splits per learning-curve point
    semi_splits: int = 5  # the same, per semi-supervised point
    curve_train_shares: tuple[float, ...] = (0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
    labelled_shares: tuple[float, ...] = (0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
    self_training_share: float = 0.05  # of the training part, adopted per round
    self_training_rounds: int = 10
    spreading_neighbours: int = 7
    # Which SVM solver fits (`knotlog.analysis.learn.solvers`): the paper's rows use LIBSVM
    # unless `solver` is liblinear; the other sections use what `solver` means here.
    solver: str = solvers.AUTO
    liblinear_from_steps: int = solvers.LIBLINEAR_FROM_STEPS  # where auto turns to LIBLINEAR
    liblinear: LinearSettings = field(default_factory=LinearSettings)

    @property
    def paper(self) -> bool:
        return self.protocol in ("paper", "all")

    @property
    def nested(self) -> bool:
        return self.protocol in ("nested", "all")

    def paper_solver(self) -> str:
        """The solver of the paper's protocol: LIBSVM, the paper's, unless forced."""
        return solvers.LIBLINEAR if self.solver == solvers.LIBLINEAR else solvers.LIBSVM

    def fit_solver(self, n_steps: int) -> str:
        """The solver of the nested cross-validation, its controls and curves."""
        return solvers.resolve(self.solver, n_steps, liblinear_from_steps=self.liblinear_from_steps)

    def as_json(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("workers")  # results do not depend on it
        return out
