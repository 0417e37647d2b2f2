"""Drag the working end out so the rope lies extended, creating no crossing."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from recorder.primitives.base import Motion, Outcome, Primitive, Scene, Variation, across
from recorder.primitives.frames import end_to_end_m, unit, xyz
from recorder.topology import Topology
from recorder.trajectory import GripperTrajectory

STAGING_XY = np.array([0.40, -0.02])  # where the working end is laid, room for the loop


class Straighten(Primitive):
    name = "straighten"
    grippers = ("right",)
    crossings_expected = 0

    def plan(
        self, scene: Scene, variation: Variation, rng: np.random.Generator
    ) -> tuple[GripperTrajectory, ...]:
        rope = scene.rope
        a, b = rope.point_at(0.0), rope.point_at(0.985)
        out = STAGING_XY - a[:2]
        reach = min(0.82 * rope.length_m, float(np.linalg.norm(out)))
        target = a[:2] + reach * unit(out) + np.asarray(variation.target_offset_m)
        carry = 0.03 * variation.height_scale
        m = Motion("right", variation, rng)
        m.grasp_at(b, across(rope.tangent_at(0.985)))
        m.move(xyz(b[:2], carry), 0.4, jitter=False)
        m.move(xyz(0.5 * (b[:2] + target), carry), 0.7)
        m.move(xyz(target, carry), 0.7)
        m.move(xyz(target, 0.008), 0.3, jitter=False)
        m.release()
        return (m.go_home(),)

    def post_condition(
        self, before: Topology, after: Topology, links: NDArray[np.float64]
    ) -> Outcome:
        if after.n_crossings:
            return Outcome(False, "wrong_crossing")
        if end_to_end_m(links) < 0.7 * len(links) * 0.02:
            return Outcome(False, "not_extended")
        return Outcome(True, "ok")
