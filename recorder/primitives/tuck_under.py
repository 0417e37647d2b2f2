"""Tuck the working end under the loop's near side (1 -> 2 crossings, the end under).

Nothing has to pass beneath a lifted strand: the right gripper lays the end just outside
the near side, pointing into the loop; the left gripper then lifts the near side, carries
it outward over the end and lays it down, so the end now lies inside, under it.
"""

from __future__ import annotations

import numpy as np

from knotlog.recorder.exceptions import PlanningError
from knotlog.recorder.memory import EndPlacement, Memory
from knotlog.recorder.primitives.base import (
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
from knotlog.recorder.primitives.frames import unit, xyz
from knotlog.recorder.primitives.loop_geometry import first_loop

NEAR_SIDE = 0.25  # where on the loop (from its crossing) the near side is taken
END_OUT_M = 0.035  # the end is laid this far outside it, so its tip ends clear of the strands
SWING_M = 0.11  # after swinging out this far
SWING_BACK_M = 0.04  # and this far back towards the crossing
SWEEP_M = 0.08  # the near side is carried this far out, over the end
LIFT_M = 0.06
CARRY_HEIGHT_M = 0.03  # the end is carried to the near side this high
# The left jaws open only this wide on the near side: at the full 5 cm they often closed on
# a second strand too, and the held loop was dragged with the end.
NEAR_SIDE_APERTURE_M = 0.035
# The loop's far side, which the tuck leaves where it is: pass_through carries the end
# over it (a fraction range of the loop from its crossing).
FAR_SIDE = (0.5, 0.92)
END_FRACTION = 0.985  # where the end is held: its tip lies this much of the rope ahead
TIP_AHEAD_M = (1.0 - END_FRACTION) * 0.8  # of the 0.8 m rope


class TuckUnder(Primitive):
    name = "tuck_under"
    grippers = ("left", "right")
    crossings_expected = 1

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        rope = scene.rope
        loop = first_loop(rope.skeleton_in_world, scene.topology)
        if loop is None:
            raise PlanningError(self.name, "no loop in view")
        q = loop.point_at(NEAR_SIDE)
        out = loop.outward(q)
        along = unit(loop.point_at(NEAR_SIDE + 0.05)[:2] - loop.point_at(NEAR_SIDE - 0.05)[:2])
        offset = np.asarray(variation.target_offset_m)

        # Left: hold the near side down while the end is brought in beside it.
        left = Motion("left", variation, rng)
        left.grasp_at(q, across(along), aperture_m=NEAR_SIDE_APERTURE_M)

        # Right: swing the end out wide, back towards the crossing, then bring it in
        # radially, so the tail stays clear of the sweep and its last stretch points at q.
        b = rope.point_at(END_FRACTION)
        right = Motion("right", variation, rng)
        right.grasp_at(b, across(rope.tangent_at(END_FRACTION)))
        carry = CARRY_HEIGHT_M * variation.height_scale
        right.move(xyz(b[:2], carry), 0.3, jitter=False)
        right.move(xyz(q[:2] + SWING_M * out - SWING_BACK_M * along, carry), 0.8)
        approach = right.position
        right.move(xyz(q[:2] + END_OUT_M * out + offset, GRASP_HEIGHT_M), 0.5)
        laid = right.position
        right.release()

        # Left: then lift the near side, carry it out over the end and lay it down beyond.
        left.wait_until(right.time_s)
        lift = LIFT_M * variation.height_scale
        left.move(xyz(q[:2] + 0.4 * SWEEP_M * out, lift), 0.5)
        left.move(xyz(q[:2] + SWEEP_M * out, 0.7 * lift), 0.5)
        left.move(xyz(q[:2] + SWEEP_M * out, 0.008), 0.3, jitter=False)
        left.release()
        end = left.time_s
        placement = EndPlacement.laid("right", laid, laid - approach, TIP_AHEAD_M)
        n = len(loop.points)
        far_side = loop.points[round(FAR_SIDE[0] * (n - 1)) : round(FAR_SIDE[1] * (n - 1)) + 1]
        return Plan(
            (left.go_home(), right.wait_until(end).go_home()),
            working_end=placement,
            far_side_xy=np.asarray(far_side[:, :2], dtype=np.float64),
        )

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if after.topology.sequence != "uoou":
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")
