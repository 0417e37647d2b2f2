"""The primitive interface: a planner that sees only the scene cloud, and a post-condition
judged on the rope's physical state."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.executor import StepTrace
from knotlog.recorder.geometry import Pose
from knotlog.recorder.memory import EndPlacement, Memory

if TYPE_CHECKING:
    from knotlog.recorder.perception import RopeEstimate
from knotlog.recorder.topology import Topology
from knotlog.recorder.trajectory import GripperTrajectory, Waypoint
from knotlog.recorder.world import HOMES

GRASP_HEIGHT_M = 0.006  # tool point just above the rope's centre line
MIN_COVERAGE = 0.9  # of the footprint explained by the skeleton, to trust what is seen
MIN_LENGTH_SEEN = 0.85  # of the rope's first-seen length


@dataclass(frozen=True)
class Scene:
    """What a planner may use: the camera's cloud and what perception made of it."""

    points_in_world: NDArray[np.float32]
    rope: RopeEstimate  # oriented so that fraction 0 is the standing end, 1 the working end
    topology: Topology  # of the perceived skeleton

    def readable(self, memory: Memory) -> bool:
        """Whether the skeleton explains what the camera sees: it covers nearly all of the
        rope's footprint and is nearly as long as the rope was in the first picture."""
        length = memory.rope_length_m or self.rope.length_m
        return self.rope.coverage >= MIN_COVERAGE and self.rope.length_m >= (
            MIN_LENGTH_SEEN * length
        )


@dataclass(frozen=True)
class Variation:
    """Per-step execution variation, drawn before the step runs and independent of how it
    ends. `noise` = 0 gives the nominal plan."""

    grasp_offset_m: tuple[float, float]
    target_offset_m: tuple[float, float]
    height_scale: float
    speed_scale: float
    jitter_m: float

    @classmethod
    def draw(cls, rng: np.random.Generator, noise: float) -> Variation:
        g = rng.normal(0.0, 0.011 * noise, size=2)
        t = rng.normal(0.0, 0.03 * noise, size=2)
        return cls(
            grasp_offset_m=(float(g[0]), float(g[1])),
            target_offset_m=(float(t[0]), float(t[1])),
            height_scale=float(rng.uniform(1.0 - 0.45 * noise, 1.0 + 0.3 * noise)),
            speed_scale=float(rng.uniform(1.0 - 0.25 * noise, 1.0 + 0.8 * noise)),
            jitter_m=0.012 * noise,
        )

    @classmethod
    def nominal(cls) -> Variation:
        return cls((0.0, 0.0), (0.0, 0.0), 1.0, 1.0, 0.0)


@dataclass(frozen=True)
class Plan:
    """A step's trajectories, where the planner means the moved rope point to end up (the
    post-condition checks it got there), and what the robot remembers of this step when it
    succeeds (`knotlog.recorder.memory`): where it lays the working end down, and the loop's far
    side as it saw it."""

    trajectories: tuple[GripperTrajectory, ...]
    goal_xy: NDArray[np.float64] | None = None
    working_end: EndPlacement | None = None
    far_side_xy: NDArray[np.float64] | None = None  # the loop's far side as seen (x, y)


@dataclass(frozen=True)
class RopeState:
    """The settled rope as physics has it: link centres walked from the standing end."""

    links: NDArray[np.float64]
    topology: Topology

    def nearest_link_m(self, xy: NDArray[np.float64]) -> float:
        return float(np.min(np.linalg.norm(self.links[:, :2] - xy, axis=1)))


@dataclass(frozen=True)
class Outcome:
    success: bool
    reason: str


class Primitive(ABC):
    name: ClassVar[str]
    grippers: ClassVar[tuple[str, ...]]
    crossings_expected: ClassVar[int]  # perceived crossings this primitive starts from
    # Whether the planner needs the rope's skeleton (its order, loop, crossings), or can
    # act on the footprint alone when the camera cannot untangle the rope.
    needs_skeleton: ClassVar[bool] = True

    @abstractmethod
    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        """The step's plan from this picture and what the robot remembers, nothing else."""

    @abstractmethod
    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        """Judge the settled rope after the step against the rope before it."""

    def judge(self, before: RopeState, after: RopeState, plan: Plan, trace: StepTrace) -> Outcome:
        """The post-condition decides success; a failure's reason names the first thing
        that went wrong physically (a grasp that held nothing, a link that slipped)."""
        outcome = self.post_condition(before, after, plan)
        if outcome.success:
            return outcome
        if trace.missed_grasp:
            return Outcome(False, "missed_grasp")
        if trace.slipped:
            return Outcome(False, "slipped")
        return outcome


class Motion:
    """Builds one gripper's waypoints: a small fluent helper so planners read as steps."""

    def __init__(self, gripper: str, variation: Variation, rng: np.random.Generator) -> None:
        self.gripper = gripper
        self.v = variation
        self.rng = rng
        home = HOMES[gripper]
        self.time_s = 0.0
        self.closed = False
        self.opening_m: float | None = None  # open-jaw width asked for; None: the widest
        self.yaw = 0.0
        self.position = np.asarray(home.position)
        self.waypoints: list[Waypoint] = [Waypoint(0.0, home, False)]

    def _add(self, position: NDArray[np.float64], duration_s: float, jitter: bool) -> Motion:
        p = np.asarray(position, dtype=np.float64).copy()
        if jitter and self.v.jitter_m > 0:
            p[:2] += self.rng.normal(0.0, self.v.jitter_m, size=2)
        self.time_s += duration_s / self.v.speed_scale
        self.position = p
        pose = Pose.top_down(p, self.yaw)
        self.waypoints.append(Waypoint(self.time_s, pose, self.closed, self.opening_m))
        return self

    def move(
        self, position: NDArray[np.float64], duration_s: float, *, jitter: bool = True
    ) -> Motion:
        return self._add(position, duration_s, jitter)

    def grasp_at(
        self,
        point: NDArray[np.float64],
        yaw: float,
        *,
        approach_m: float = 0.06,
        aperture_m: float | None = None,
    ) -> Motion:
        """Descend on a rope point with the jaws across it, then close. `aperture_m` opens
        the jaws only that wide on the way down (None: the gripper's widest), so a grasp
        next to another strand closes on this one alone."""
        self.yaw = yaw
        self.opening_m = aperture_m
        target = np.asarray(point, dtype=np.float64).copy()
        target[:2] += self.v.grasp_offset_m
        target[2] = GRASP_HEIGHT_M
        self._add(target + [0.0, 0.0, approach_m], 0.8, False)
        self._add(target, 0.35, False)
        self.closed = True
        return self._add(target, 0.15, False)

    def release(self, *, lift_m: float = 0.08) -> Motion:
        self.closed = False
        self.opening_m = None
        self._add(self.position, 0.15, False)
        return self._add(self.position + [0.0, 0.0, lift_m], 0.3, False)

    def wait_until(self, time_s: float) -> Motion:
        """Hold still until another gripper's motion reaches `time_s`."""
        self.time_s = max(self.time_s, time_s)
        return self._add(self.position, 0.0, False)

    def go_home(self) -> GripperTrajectory:
        home = HOMES[self.gripper]
        self.yaw = 0.0
        self.time_s += 0.7 / self.v.speed_scale
        self.waypoints.append(Waypoint(self.time_s, home, False))
        return GripperTrajectory(self.gripper, tuple(self.waypoints))


def across(tangent_xy: NDArray[np.float64]) -> float:
    """Yaw that puts the jaw axis (tool y) across a rope with this tangent."""
    return float(np.arctan2(tangent_xy[1], tangent_xy[0]))
