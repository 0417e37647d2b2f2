"""The robot's knot-tying policy: what it sees, what it tries next, with what variation,
and when it gives up. It reads the camera's cloud and its own `Memory`, never the
simulator (see `knotlog.recorder.memory` for the rule), and is told each step's judged label.

The environment (`knotlog.recorder.environment`) and the episode loop
(`knotlog.recorder.episode`) know nothing of this state machine, so another policy (for
example one that asks a classifier before it moves) can take its place: anything with
`finished`, `act` and `learn`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder import perception
from knotlog.recorder.exceptions import PlanningError
from knotlog.recorder.memory import Memory
from knotlog.recorder.primitives import SEQUENCE, Plan, Primitive, Scene, Variation
from knotlog.recorder.records import GuardChoice
from knotlog.recorder.settings import EpisodeSettings
from knotlog.recorder.topology import Topology, analyse
from knotlog.recorder.trajectory import StepPlan

MAX_BLIND_RETRIES = 2  # actions on a rope the camera cannot read (see choose_primitive)
# Until pass_through has succeeded no knot is tied: a failure that leaves crossings no
# primitive starts from is undone by straighten.
LAST_UNKNOTTED = [p.name for p in SEQUENCE].index("pass_through")
PLAN_STREAM = 1  # the episode seed's stream of variation draws (0: scene, 2: camera)


def step_rng(seed: int, step: int) -> np.random.Generator:
    """The random stream of one step's variation and plan: a function of the episode's
    seed and the step's index alone, so a step can be planned again from its log."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(PLAN_STREAM, step)))


def draw_variation(rng: np.random.Generator, noise: float) -> Variation:
    """The step's variation, drawn first from its stream (nominal at noise 0)."""
    return Variation.draw(rng, noise) if noise > 0 else Variation.nominal()


@dataclass(frozen=True)
class Action:
    """What the policy decided for one step, and the plan that carries it out."""

    step: int
    primitive: Primitive
    variation: Variation
    scene: Scene
    plan: Plan
    guard: GuardChoice | None = None  # what the guard chose (`knotlog.recorder.guard`)

    def step_plan(self) -> StepPlan:
        return StepPlan(self.primitive.name, self.plan.trajectories)


@dataclass(frozen=True)
class Stop:
    """The policy ends the episode; `reason` says why (a word, for logs and queries)."""

    reason: str


STOP_REASONS = (
    "knot_tied",  # tighten succeeded: the sequence is done
    "too_many_failures",  # EpisodeSettings.max_failures
    "rope_not_found",  # the cloud holds nothing that looks like a rope
    "unreadable",  # a failure left a tangle the camera cannot read, after MAX_BLIND_RETRIES
    "tangled",  # straighten failed to lay out a tangle a failure left
    "no_primitive",  # the rope is in no state a primitive starts from
    "cannot_plan",  # the chosen primitive found nothing to act on
    "guard_gave_up",  # no candidate cleared the guard's --threshold (knotlog.recorder.guard)
)


class Policy(Protocol):
    """What the episode loop asks of a policy."""

    memory: Memory

    def finished(self) -> Stop | None: ...

    def act(self, step: int, points_in_world: NDArray[np.float32]) -> Action | Stop: ...

    def learn(self, action: Action, success: bool) -> None: ...


def perceive(points_in_world: NDArray[np.float32], memory: Memory) -> tuple[Scene, Memory]:
    """The scene as the robot sees it, its skeleton walked from the standing end it
    follows (the end nearer world -x in the first picture, then the end nearer the one it
    saw there last); raises `perception.RopeNotFound`."""
    rope = perception.estimate_rope(points_in_world)
    ends = rope.ends_in_world[:, :2]
    if memory.standing_end_xy is None:
        first_is_standing = ends[0, 0] <= ends[1, 0]
    else:
        d = np.linalg.norm(ends - np.asarray(memory.standing_end_xy), axis=1)
        first_is_standing = bool(d[0] <= d[1])
    if not first_is_standing:
        rope = rope.reversed()
    memory = memory.seen(rope.ends_in_world[0, :2], rope.length_m).check_against(points_in_world)
    return Scene(points_in_world, rope, analyse(rope.skeleton_in_world)), memory


def choose_primitive(
    progress: int, last_failed: bool, perceived: Topology, *, readable: bool = True
) -> int | None:
    """The primitive to try next, or None when the rope is in no state a primitive starts
    from. The sequence moves on after a success. After a failure the robot goes back to
    the latest primitive of the sequence (up to the failed one) that starts from the
    crossings it sees: it retries the failed one, starts over from `straighten` when the
    rope shows no crossing or, before a knot can be tied (up to `pass_through`), when it
    shows crossings no primitive starts from. It gives up when it sees no such state after
    that; when a failed `straighten` left crossings or a rope it cannot read (pulling the
    end again rarely undoes a tangle: docs/simulator.md); and when it cannot read the rope
    well enough to trust what it sees (a tangle it only partly traced) and the failed
    primitive needs to (all but `straighten` and `tighten`)."""
    if not last_failed:
        return progress
    if progress == 0 and (not readable or perceived.n_crossings):
        return None  # straighten failed to undo a tangle: pulling again rarely does
    if not readable:
        # Only a primitive that plans from the footprint alone can act on a tangle the
        # camera cannot read: a knot that was pulled on is pulled on again, and before a
        # knot is tied the end is drawn out straight by its tip.
        if not SEQUENCE[progress].needs_skeleton:
            return progress
        return 0 if progress <= LAST_UNKNOTTED and not SEQUENCE[0].needs_skeleton else None
    if perceived.n_crossings == SEQUENCE[progress].crossings_expected:
        return progress
    if perceived.n_crossings == 0:
        return 0  # lay the rope out again before the next loop
    for index in range(progress - 1, 0, -1):
        if SEQUENCE[index].crossings_expected == perceived.n_crossings:
            return index
    if progress <= LAST_UNKNOTTED:
        # No knot is tied before pass_through: drawing the working end out straight undoes
        # whatever loops a failure left, and the sequence starts over.
        return 0
    return None


class ScriptedPolicy:
    """The six primitives in order, retried or gone back on after a failure, with the
    step's variation drawn before the step runs (independent of how it ends)."""

    def __init__(self, seed: int, settings: EpisodeSettings) -> None:
        self.seed, self.settings = seed, settings
        self.memory = Memory()
        self.progress = 0  # index into SEQUENCE of the next primitive after a success
        self.failures = 0
        self.last_failed = False
        self.blind_retries = 0

    def finished(self) -> Stop | None:
        if self.progress == len(SEQUENCE):
            return Stop("knot_tied")
        if self.failures >= self.settings.max_failures:
            return Stop("too_many_failures")
        return None

    def act(self, step: int, points_in_world: NDArray[np.float32]) -> Action | Stop:
        try:
            scene, self.memory = perceive(points_in_world, self.memory)
        except perception.RopeNotFound:
            return Stop("rope_not_found")
        can_read = scene.readable(self.memory)
        if self.last_failed and not can_read:
            self.blind_retries += 1  # acting on a rope it cannot read: MAX_BLIND_RETRIES times
            if self.blind_retries > MAX_BLIND_RETRIES:
                return Stop("unreadable")
        index = choose_primitive(self.progress, self.last_failed, scene.topology, readable=can_read)
        if index is None:
            return Stop(self._why_nothing_fits(can_read))
        action = self.plan_step(step, SEQUENCE[index], scene)
        if isinstance(action, Action):
            self.progress = index
        return action

    def plan_step(self, step: int, primitive: Primitive, scene: Scene) -> Action | Stop:
        """The chosen primitive's plan for this step, with the variation drawn first from
        the step's stream (the guarded policy draws several and picks one)."""
        rng = step_rng(self.seed, step)
        variation = draw_variation(rng, self.settings.noise)
        try:
            plan = primitive.plan(scene, self.memory, variation, rng)
        except PlanningError:
            return Stop("cannot_plan")
        return Action(step, primitive, variation, scene, plan)

    def _why_nothing_fits(self, can_read: bool) -> str:
        if self.last_failed and self.progress == 0:
            return "tangled"
        return "no_primitive" if can_read or not self.last_failed else "unreadable"

    def learn(self, action: Action, success: bool) -> None:
        plan = action.plan
        self.memory = self.memory.after_step(
            action.step, success, working_end=plan.working_end, far_side_xy=plan.far_side_xy
        )
        self.last_failed = not success
        if success:
            self.progress += 1
        else:
            self.failures += 1
