"""Runs a step plan in a world, tick by tick, and traces what the grippers and rope did."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from recorder.geometry import Pose
from recorder.trajectory import StepPlan
from recorder.world import World

GRIPPER_SAMPLE_TICKS = 4  # 60 Hz at 240 Hz physics
ROPE_SAMPLE_TICKS = 12  # 20 Hz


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
    for tick in range(n_ticks + 1):
        for name, (positions, quats, closed) in sampled.items():
            gripper = world.grippers[name]
            gripper.drive_to(positions[tick], quats[tick])
            if closed[tick] and not gripper.closed:
                trace.grasps.append((name, gripper.close(rope.body_ids, rope.params.radius_m)))
            elif not closed[tick] and gripper.closed:
                gripper.open()
            slipped = gripper.check_slip() if tick % 2 == 0 else ()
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
        world.step()
    for gripper in world.grippers.values():
        if gripper.closed:
            gripper.open()
    world.settle()
    return trace
