"""Runs a step plan in a world, tick by tick, and traces what the grippers and rope did."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.geometry import Pose
from knotlog.recorder.gripper import Gripper
from knotlog.recorder.trajectory import GripperTrajectory, StepPlan
from knotlog.recorder.world import SETTLE_SPEED_M_S, World

GRIPPER_SAMPLE_TICKS = 4  # 60 Hz at 240 Hz physics
ROPE_SAMPLE_TICKS = 12  # 20 Hz
# Open jaws with the tool point this high cannot touch a rope lying on the table (its
# fingertips end 2 cm below the tool point; a resting rope is 1 cm thick).
CLEARANCE_M = 0.10
REST_CHECK_TICKS = 6


@dataclass(frozen=True)
class GripperSample:
    log_time_ns: int
    gripper: str
    pose: Pose
    aperture_m: float
    closed: bool
    held_links: tuple[int, ...]


@dataclass(frozen=True)
class RopeSample:
    log_time_ns: int
    link_centres_in_world: NDArray[np.float64]


@dataclass
class StepTrace:
    """What happened while a plan ran: samples, and the grasp events the label needs."""

    gripper_samples: list[GripperSample] = field(default_factory=list)
    rope_samples: list[RopeSample] = field(default_factory=list)
    grasps: list[tuple[str, tuple[int, ...]]] = field(default_factory=list)
    slips: list[tuple[str, tuple[int, ...]]] = field(default_factory=list)

    @property
    def missed_grasp(self) -> bool:
        return any(not held for _, held in self.grasps)

    @property
    def slipped(self) -> bool:
        return bool(self.slips)


def execute(world: World, plan: StepPlan) -> StepTrace:
    """Drive the grippers along the plan; return home and let the rope settle after."""
    assert world.rope is not None
    rope = world.rope
    trace = StepTrace()
    dt_ns = world.physics.time_step_ns
    n_ticks = int(np.ceil(plan.duration_s * 1e9 / dt_ns))
    tick_times_s = np.arange(n_ticks + 1, dtype=np.float64) * (dt_ns * 1e-9)
    drives = [_Drive.of(world, t, tick_times_s) for t in plan.trajectories]
    # While every gripper is open and high above a rope at rest (coming in from home,
    # going back), physics has nothing to do: the grippers are placed on their path and
    # the clock moves on. A rope that is still moving is simulated until it rests.
    clear = _clear_of_the_rope(drives, n_ticks + 1)
    coasting = False
    for tick in range(n_ticks + 1):
        if not clear[tick]:
            coasting = False
        elif not coasting and tick % REST_CHECK_TICKS == 0:
            coasting = float(np.max(rope.link_speeds())) < SETTLE_SPEED_M_S
        for drive in drives:
            drive.follow(tick, coasting=coasting, world=world, trace=trace)
        _sample(world, tick, trace)
        if coasting:
            world.coast()
        else:
            world.step()
    for gripper in world.grippers.values():
        if gripper.closed:
            gripper.open()
    world.settle()
    return trace


@dataclass
class _Drive:
    """One gripper's commanded path over a step's ticks, and the opening last commanded."""

    name: str
    gripper: Gripper
    positions: NDArray[np.float64]
    quats: NDArray[np.float64]
    closed: NDArray[np.bool_]
    # Only trajectories that ask for a narrower open jaw drive the fingers while open.
    openings: list[float | None] | None
    commanded_opening: float | None = None

    @classmethod
    def of(
        cls, world: World, trajectory: GripperTrajectory, times_s: NDArray[np.float64]
    ) -> _Drive:
        positions, quats, closed = trajectory.sample(times_s)
        narrows = any(w.opening_m is not None for w in trajectory.waypoints)
        openings = trajectory.openings(times_s) if narrows else None
        gripper = world.grippers[trajectory.gripper]
        return cls(trajectory.gripper, gripper, positions, quats, closed, openings)

    def follow(self, tick: int, *, coasting: bool, world: World, trace: StepTrace) -> None:
        """Move to the tick's pose (placed while coasting), open, narrow or close the jaws
        as commanded, and check for slip every other simulated tick."""
        gripper = self.gripper
        if coasting:
            gripper.place_at(self.positions[tick], self.quats[tick])
        else:
            gripper.drive_to(self.positions[tick], self.quats[tick])
        closed = self.closed[tick]
        if self.openings is not None and not gripper.closed and not closed:
            opening = self.openings[tick]
            if self.commanded_opening != opening:
                gripper.set_opening(opening)
                self.commanded_opening = opening
        if closed and not gripper.closed:
            assert world.rope is not None
            rope = world.rope
            trace.grasps.append((self.name, gripper.close(rope.body_ids, rope.params.radius_m)))
        elif not closed and gripper.closed:
            gripper.open()
            self.commanded_opening = None  # open() went back to the widest opening
        slipped = gripper.check_slip() if tick % 2 == 0 and not coasting else ()
        if slipped:
            trace.slips.append((self.name, slipped))


def _sample(world: World, tick: int, trace: StepTrace) -> None:
    """The grippers' and the rope's samples due at this tick."""
    if tick % GRIPPER_SAMPLE_TICKS == 0:
        for name, gripper in world.grippers.items():
            trace.gripper_samples.append(
                GripperSample(
                    world.time_ns,
                    name,
                    gripper.pose(),
                    gripper.aperture_m(),
                    gripper.closed,
                    gripper.held_links,
                )
            )
    if tick % ROPE_SAMPLE_TICKS == 0:
        assert world.rope is not None
        trace.rope_samples.append(RopeSample(world.time_ns, world.rope.link_positions()))


def _clear_of_the_rope(drives: list[_Drive], n_ticks: int) -> NDArray[np.bool_]:
    """Per tick: every planned gripper is open and above CLEARANCE_M (the others are home)."""
    clear = np.ones(n_ticks, dtype=bool)
    for drive in drives:
        clear &= (drive.positions[:, 2] >= CLEARANCE_M) & ~drive.closed
    return clear
