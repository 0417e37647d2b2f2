"""Drag the working end out so the rope lies extended, creating no crossing."""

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

STAGING_XY = np.array([0.40, -0.02])  # the working end is laid towards here, room for the loop
REACH = 0.85  # of the rope's length, from the standing end: the rope ends up nearly straight
BOUNDS_M = np.array([0.45, 0.32])  # and the end stays well inside the camera's view
GOAL_TOLERANCE_M = 0.06


class Straighten(Primitive):
    name = "straighten"
    grippers = ("right",)
    crossings_expected = 0

    def plan(self, scene: Scene, variation: Variation, rng: np.random.Generator) -> Plan:
        rope = scene.rope
        a, b = rope.point_at(0.0), rope.point_at(0.985)
        out = unit(STAGING_XY - a[:2])
        reach = REACH * rope.length_m
        with np.errstate(divide="ignore"):
            room = np.where(out > 0, BOUNDS_M - a[:2], -BOUNDS_M - a[:2]) / out
        reach = max(min(reach, float(np.min(np.abs(room)))), 0.0)
        goal = a[:2] + reach * out
        target = goal + np.asarray(variation.target_offset_m)
        carry = 0.03 * variation.height_scale
        m = Motion("right", variation, rng)
        m.grasp_at(b, across(rope.tangent_at(0.985)))
        m.move(xyz(b[:2], carry), 0.4, jitter=False)
        m.move(xyz(0.5 * (b[:2] + target), carry), 0.7)
        m.move(xyz(target, carry), 0.7)
        m.move(xyz(target, 0.008), 0.3, jitter=False)
        m.release()
        return Plan((m.go_home(),), goal_xy=goal)

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if after.topology.n_crossings:
            return Outcome(False, "wrong_crossing")
        assert plan.goal_xy is not None
        if np.linalg.norm(after.links[-1, :2] - plan.goal_xy) > GOAL_TOLERANCE_M:
            return Outcome(False, "end_off_target")
        if end_to_end_m(after.links) < 0.7 * len(after.links) * 0.02:
            return Outcome(False, "not_extended")
        return Outcome(True, "ok")
