"""Carry the working end out of the loop over its far side: the overhand diagram."""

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


class PassThrough(Primitive):
    name = "pass_through"
    grippers = ("right",)
    crossings_expected = 2

    def plan(
        self, scene: Scene, variation: Variation, rng: np.random.Generator
    ) -> tuple[GripperTrajectory, ...]:
        rope = scene.rope
        loop = first_loop(rope.skeleton_in_world, scene.topology)
        if loop is None:
            raise PlanningError(self.name, "no loop in view")
        r = loop.point_at(0.75)
        exit_xy = r[:2] + 0.08 * loop.outward(r) + np.asarray(variation.target_offset_m) * 0.5
        b = rope.point_at(0.985)
        lift = 0.07 * variation.height_scale
        m = Motion("right", variation, rng)
        m.grasp_at(b, across(rope.tangent_at(0.985)))
        m.move(xyz(b[:2], lift), 0.5, jitter=False)
        m.move(xyz(r[:2], lift), 0.8)
        m.move(xyz(exit_xy, lift * 0.5), 0.6)
        m.move(xyz(exit_xy, GRASP_HEIGHT_M), 0.3, jitter=False)
        m.release()
        return (m.go_home(),)

    def post_condition(
        self, before: Topology, after: Topology, links: NDArray[np.float64]
    ) -> Outcome:
        if not after.overhand:
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")
