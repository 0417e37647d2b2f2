"""Pin the rope's middle with the left gripper; carry the working end round it and lay
it over the standing part: one crossing, the working strand over (0 -> 1)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from recorder.primitives.base import (
    GRASP_HEIGHT_M,
    Motion,
    Outcome,
    Primitive,
    Scene,
    Variation,
    across,
)
from recorder.primitives.frames import rope_axes, xyz
from recorder.topology import Topology
from recorder.trajectory import GripperTrajectory

PIN_FRACTION = 0.48
# The working end's path around the pin, in the rope frame (u along the rope, v left).
LOOP_PATH_UV = ((0.12, 0.14), (-0.02, 0.16), (-0.10, -0.02), (-0.12, -0.14))


class MakeLoop(Primitive):
    name = "make_loop"
    grippers = ("left", "right")
    crossings_expected = 0

    def plan(
        self, scene: Scene, variation: Variation, rng: np.random.Generator
    ) -> tuple[GripperTrajectory, ...]:
        rope = scene.rope
        u, v = rope_axes(rope.point_at(0.0), rope.point_at(1.0))
        pin, b = rope.point_at(PIN_FRACTION), rope.point_at(0.985)
        right = Motion("right", variation, rng)
        right.grasp_at(b, across(rope.tangent_at(0.985)))
        lift = 0.15 * variation.height_scale
        right.move(xyz(b[:2], lift), 0.7, jitter=False)
        heights = (lift, 0.8 * lift, 0.05, GRASP_HEIGHT_M)
        scale = 1.0 + 0.5 * np.asarray(variation.target_offset_m)
        for (du, dv), z in zip(LOOP_PATH_UV, heights, strict=True):
            right.move(xyz(pin[:2] + du * scale[0] * u + dv * scale[1] * v, z), 0.8)
        right.release(lift_m=0.1)

        left = Motion("left", variation, rng)
        left.grasp_at(pin, across(rope.tangent_at(PIN_FRACTION)))
        left.wait_until(right.time_s - 0.4)
        left.release()
        return (left.go_home(), right.go_home())

    def post_condition(
        self, before: Topology, after: Topology, links: NDArray[np.float64]
    ) -> Outcome:
        if after.sequence != "uo":
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")
