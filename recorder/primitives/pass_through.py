"""Carry the tucked end across the loop and out over its far side: the overhand diagram
(2 -> 3 crossings, the end over)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from recorder.exceptions import PlanningError
from recorder.memory import Memory
from recorder.primitives.base import (
    GRASP_HEIGHT_M,
    Motion,
    Outcome,
    Plan,
    Primitive,
    RopeState,
    Scene,
    Variation,
    across,
)
from recorder.primitives.footprint_loop import footprint_loop
from recorder.primitives.frames import xyz
from recorder.primitives.loop_geometry import first_loop
from recorder.primitives.tucked_end import (
    END_APERTURE_M,
    grasp_inside,
    grasp_remembered,
    grasp_untraced,
    working_end_grasp,
)

CARRY_M = 0.08  # high enough that the trailing tail rides over the far side
EXIT_M = 0.07  # how far beyond the far side the end is laid


class PassThrough(Primitive):
    name = "pass_through"
    grippers = ("right",)
    crossings_expected = 2

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        rope = scene.rope
        # The skeleton often misses the tucked rope's crossing; the footprint shows the loop.
        loop = first_loop(rope.skeleton_in_world, scene.topology) or footprint_loop(
            scene.points_in_world, rope.ends_in_world[0]
        )
        if loop is None:
            raise PlanningError(self.name, "no loop in view")
        # Grasp the end alone: where the robot laid it (when the last step did), else
        # inside the loop, else where the skeleton did not trace it, else just behind the
        # skeleton's (or the footprint's) working end.
        remembered = memory.working_end
        b, tangent = (
            (remembered and grasp_remembered(remembered, scene.points_in_world))
            or grasp_inside(loop.points, scene.points_in_world, rope.ends_in_world[0])
            or grasp_untraced(rope, scene.points_in_world)
            or working_end_grasp(rope, scene.points_in_world)
        )
        # The far side is the part of the loop straight across from the tucked end.
        r = loop.point_at(_far_fraction(loop.points, b))
        out = loop.outward(r)
        exit_xy = r[:2] + EXIT_M * out + np.asarray(variation.target_offset_m) * 0.5
        lift = CARRY_M * variation.height_scale
        m = Motion("right", variation, rng)
        m.grasp_at(b, across(tangent), aperture_m=END_APERTURE_M)
        m.move(xyz(b[:2], lift), 0.5, jitter=False)
        m.move(xyz(r[:2], lift), 0.8)
        m.move(xyz(exit_xy, 0.4 * lift), 0.6)
        m.move(xyz(exit_xy, GRASP_HEIGHT_M), 0.3, jitter=False)
        m.release()
        return Plan((m.go_home(),))

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if not after.topology.overhand:
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")


def _far_fraction(points: NDArray[np.float64], end: NDArray[np.float64]) -> float:
    """Fraction along the loop of its point farthest from the end, kept off both ends."""
    d = np.linalg.norm(points[:, :2] - end[:2], axis=1)
    return float(np.clip(np.argmax(d) / (len(points) - 1), 0.4, 0.85))
