"""Runs a step plan in a world, tick by tick, and traces what the grippers and rope did."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.geometry import Pose
from knotlog.recorder.trajectory import StepPlan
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
    sampled = {t.gripper: t.sample(tick_times_s) for t in plan.trajectories}
    # Only trajectories that ask for a narrower open jaw drive the fingers while open.
    openings = {
        t.gripper: t.openings(tick_times_s)
        for t in plan.trajectories
        if any(w.opening_m is not None for w in t.waypoints)
    }
    commanded: dict[str, float | None] = {}
    # While every gripper is open and high above a rope at rest (coming in from home,
    # going back), physics has nothing to do: the grippers are placed on their path and
    # the clock moves on. A rope that is still moving is simulated until it rests.
    clear = _clear_of_the_rope(sampled, n_ticks + 1)
    coasting = False
    for tick in range(n_ticks + 1):
        if not clear[tick]:
            coasting = False
        elif not coasting and tick % REST_CHECK_TICKS == 0:
            coasting = float(np.max(rope.link_speeds())) < SETTLE_SPEED_M_S
        for name, (positions, quats, closed) in sampled.items():
            gripper = world.grippers[name]
            if coasting:
                gripper.place_at(positions[tick], quats[tick])
            else:
                gripper.drive_to(positions[tick], quats[tick])
            if name in openings and not gripper.closed and not closed[tick]:
                opening = openings[name][tick]
                if commanded.get(name, -1.0) != opening:
                    gripper.set_opening(opening)
                    commanded[name] = opening
            if closed[tick] and not gripper.closed:
                trace.grasps.append((name, gripper.close(rope.body_ids, rope.params.radius_m)))
            elif not closed[tick] and gripper.closed:
                gripper.open()
                commanded.pop(name, None)  # open() went back to the widest opening
            slipped = gripper.check_slip() if tick % 2 == 0 and not coasting else ()
            if slipped:
                trace.slips.append((name, slipped))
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
            trace.rope_samples.append(RopeSample(world.time_ns, rope.link_positions()))
        if coasting:
            world.coast()
        else:
            world.step()
    for gripper in world.grippers.values():
        if gripper.closed:
            gripper.open()
    world.settle()
    return trace


def _clear_of_the_rope(
    sampled: dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]],
    n_ticks: int,
) -> NDArray[np.bool_]:
    """Per tick: every planned gripper is open and above CLEARANCE_M (the others are home)."""
    clear = np.ones(n_ticks, dtype=bool)
    for positions, _, closed in sampled.values():
        clear &= (positions[:, 2] >= CLEARANCE_M) & ~closed
    return clear
