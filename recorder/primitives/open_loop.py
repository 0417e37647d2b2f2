"""Drag the loop's far side outward so there is room to pass the end through it."""

from __future__ import annotations

import numpy as np

from knotlog.recorder.exceptions import PlanningError
from knotlog.recorder.memory import Memory
from knotlog.recorder.primitives.base import (
    Motion,
    Outcome,
    Plan,
    Primitive,
    RopeState,
    Scene,
    Variation,
    across,
)
from knotlog.recorder.primitives.frames import polygon_area, xyz
from knotlog.recorder.primitives.loop_geometry import first_loop

GOAL_TOLERANCE_M = 0.015  # the pulled side must reach its goal
MIN_LOOP_AREA_M2 = 0.004
PULL_M = 0.025
FAR_SIDE = 0.65  # of the loop, walking from its crossing
WANTED_RADIUS_M = float(np.sqrt(1.5 * MIN_LOOP_AREA_M2 / np.pi))  # room above the minimum
MAX_PULL_M = 0.05


class OpenLoop(Primitive):
    name = "open_loop"
    grippers = ("right",)
    crossings_expected = 1

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        loop = first_loop(scene.rope.skeleton_in_world, scene.topology)
        if loop is None:
            raise PlanningError(self.name, "no loop in view")
        # Pull the far side straight away from the loop's centre: a narrow loop widens
        # towards round, and the extra rope slides in from the free tail.
        far = loop.point_at(FAR_SIDE)
        out = loop.outward(far)
        # A loop seen smaller than wanted is pulled farther, by what its radius lacks.
        radius = np.sqrt(polygon_area(loop.points[:, :2]) / np.pi)
        pull = float(np.clip(2.0 * (WANTED_RADIUS_M - radius), PULL_M, MAX_PULL_M))
        goal = far[:2] + pull * out
        target = goal + np.asarray(variation.target_offset_m) * 0.5
        m = Motion("right", variation, rng)
        m.grasp_at(far, across(np.array([-out[1], out[0]])))
        m.move(xyz(far[:2], 0.015 * variation.height_scale), 0.3, jitter=False)
        m.move(xyz(target, 0.015 * variation.height_scale), 0.8)
        m.move(xyz(target, 0.008), 0.2, jitter=False)
        m.release()
        return Plan((m.go_home(),), goal_xy=goal)

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if after.topology.sequence != "uo":
            return Outcome(False, "wrong_crossing")
        assert plan.goal_xy is not None
        if after.nearest_link_m(plan.goal_xy) > GOAL_TOLERANCE_M:
            return Outcome(False, "loop_not_opened")
        loop = first_loop(after.links, after.topology)
        if loop is None or polygon_area(loop.points[:, :2]) < MIN_LOOP_AREA_M2:
            return Outcome(False, "loop_too_small")
        return Outcome(True, "ok")
