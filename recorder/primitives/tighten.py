"""Grasp both tails and pull them apart: the knot must hold and the rope must lengthen."""

from __future__ import annotations

import numpy as np

from recorder.primitives.base import (
    Motion,
    Outcome,
    Plan,
    Primitive,
    RopeState,
    Scene,
    Variation,
    across,
)
from recorder.primitives.frames import end_to_end_m, unit, xyz

PULL_M = 0.07
MIN_GAIN_M = 0.03


class Tighten(Primitive):
    name = "tighten"
    grippers = ("left", "right")
    crossings_expected = 3

    def plan(self, scene: Scene, variation: Variation, rng: np.random.Generator) -> Plan:
        rope = scene.rope
        knot = rope.skeleton_in_world[:, :2].mean(axis=0)
        motions = []
        for name, fraction in (("left", 0.06), ("right", 0.94)):
            p = rope.point_at(fraction)
            out = unit(p[:2] - knot)
            m = Motion(name, variation, rng)
            m.grasp_at(p, across(rope.tangent_at(fraction)))
            pull = PULL_M * variation.height_scale
            m.move(xyz(p[:2] + pull * out, 0.012), 1.2)
            m.release()
            motions.append(m)
        end = max(m.time_s for m in motions)
        return Plan(tuple(m.wait_until(end).go_home() for m in motions))

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if not after.topology.overhand:
            return Outcome(False, "knot_lost")
        if end_to_end_m(after.links) - end_to_end_m(before.links) < MIN_GAIN_M:
            return Outcome(False, "not_tightened")
        return Outcome(True, "ok")
