"""Tuck the working end under the loop's near side (1 -> 2 crossings, the end under).

Nothing has to pass beneath a lifted strand: the right gripper lays the end just outside
the near side, pointing into the loop; the left gripper then lifts the near side, carries
it outward over the end and lays it down, so the end now lies inside, under it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from recorder.exceptions import PlanningError
from recorder.primitives.base import (
    GRASP_HEIGHT_M,
    Motion,
    Outcome,
    Primitive,
    Scene,
    Variation,
    across,
)
from recorder.primitives.frames import xyz
from recorder.primitives.loop_geometry import first_loop
from recorder.topology import Topology
from recorder.trajectory import GripperTrajectory

NEAR_SIDE = 0.25  # where on the loop (from its crossing) the near side is taken
END_OUT_M = 0.025  # the end is laid this far outside the near side
SWEEP_M = 0.09  # and the near side is carried this far out, over it
LIFT_M = 0.06


class TuckUnder(Primitive):
    name = "tuck_under"
    grippers = ("left", "right")
    crossings_expected = 1

    def plan(
        self, scene: Scene, variation: Variation, rng: np.random.Generator
    ) -> tuple[GripperTrajectory, ...]:
        rope = scene.rope
        loop = first_loop(rope.skeleton_in_world, scene.topology)
        if loop is None:
            raise PlanningError(self.name, "no loop in view")
        q = loop.point_at(NEAR_SIDE)
        out = loop.outward(q)
        tangential = np.array([-out[1], out[0]])
        offset = np.asarray(variation.target_offset_m)

        # Right: bring the end in from outside, radially, so its last stretch points at q.
        b = rope.point_at(0.985)
        right = Motion("right", variation, rng)
        right.grasp_at(b, across(rope.tangent_at(0.985)))
        right.move(xyz(b[:2], 0.03), 0.3, jitter=False)
        right.move(xyz(q[:2] + 0.09 * out, 0.03), 0.8)
        right.move(xyz(q[:2] + END_OUT_M * out + offset, GRASP_HEIGHT_M), 0.5)
        right.release()

        # Left: lift the near side and lay it down beyond the end.
        left = Motion("left", variation, rng)
        left.grasp_at(q, across(tangential))
        left.wait_until(right.time_s)
        lift = LIFT_M * variation.height_scale
        left.move(xyz(q[:2] + 0.4 * SWEEP_M * out, lift), 0.5)
        left.move(xyz(q[:2] + SWEEP_M * out, 0.7 * lift), 0.5)
        left.move(xyz(q[:2] + SWEEP_M * out, 0.008), 0.3, jitter=False)
        left.release()
        end = left.time_s
        return (left.go_home(), right.wait_until(end).go_home())

    def post_condition(
        self, before: Topology, after: Topology, links: NDArray[np.float64]
    ) -> Outcome:
        if after.sequence != "uoou":
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")
