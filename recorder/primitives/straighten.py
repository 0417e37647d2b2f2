"""Drag the working end out so the rope lies extended, creating no crossing."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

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
from knotlog.recorder.primitives.frames import end_to_end_m, unit, xyz
from knotlog.recorder.primitives.tighten import footprint_tips

STAGING_XY = np.array([0.40, -0.02])  # the working end is laid towards here, room for the loop
REACH = 0.85  # of the rope's length, from the standing end: the rope ends up nearly straight
BOUNDS_M = np.array([0.45, 0.32])  # and the end stays well inside the camera's view
GOAL_TOLERANCE_M = 0.06


class Straighten(Primitive):
    name = "straighten"
    grippers = ("right",)
    crossings_expected = 0
    needs_skeleton = False  # on a tangle it cannot read, it takes the footprint's tips

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        rope = scene.rope
        a, b = rope.point_at(0.0), rope.point_at(0.985)
        tangent = rope.tangent_at(0.985)
        if not scene.readable(memory):
            a, b, tangent = _ends_from_footprint(scene, memory)
        length = memory.rope_length_m or rope.length_m
        reach = REACH * length
        out, room = _direction_with_room(a[:2], unit(STAGING_XY - a[:2]), reach)
        reach = max(min(reach, room), 0.0)
        goal = a[:2] + reach * out
        target = goal + np.asarray(variation.target_offset_m)
        carry = 0.03 * variation.height_scale
        m = Motion("right", variation, rng)
        m.grasp_at(b, across(tangent))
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


def _room(start: NDArray[np.float64], direction: NDArray[np.float64]) -> float:
    """How far from `start` along `direction` the end may go and stay inside BOUNDS_M."""
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(direction > 0, BOUNDS_M - start, -BOUNDS_M - start) / direction
    return float(np.min(np.where(np.isfinite(room), np.abs(room), np.inf)))


def _direction_with_room(
    start: NDArray[np.float64], preferred: NDArray[np.float64], reach: float
) -> tuple[NDArray[np.float64], float]:
    """The direction nearest `preferred` (within a quarter turn) with room for `reach`,
    else the one with the most room: a standing end near the staging side of the table
    is laid out along the table instead of into its edge."""
    best: tuple[float, NDArray[np.float64]] = (-1.0, preferred)
    base = float(np.arctan2(preferred[1], preferred[0]))
    for turn in np.radians([0, 10, -10, 20, -20, 30, -30, 45, -45, 60, -60, 75, -75, 90, -90]):
        d = np.array([np.cos(base + turn), np.sin(base + turn)])
        room = _room(start, d)
        if room >= reach:
            return d, room
        if room > best[0]:
            best = (room, d)
    return best[1], best[0]


TIP_IN_M = 0.012  # the end is grasped this far in from the footprint's tip (as 0.985 is)


def _ends_from_footprint(
    scene: Scene, memory: Memory
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Standing end, working-end grasp point and the rope's direction there, from the
    footprint's tips (as tighten finds them) when the skeleton cannot be trusted: the tip
    nearer where the robot last saw the standing end is the standing end."""

    standing_seen = np.asarray(
        memory.standing_end_xy
        if memory.standing_end_xy is not None
        else scene.rope.point_at(0.0)[:2]
    )
    tip_a, tip_b, flat = footprint_tips(scene)
    if np.linalg.norm(tip_b - standing_seen) < np.linalg.norm(tip_a - standing_seen):
        tip_a, tip_b = tip_b, tip_a
    near = flat[np.linalg.norm(flat - tip_b, axis=1) <= 0.03]
    inward = unit(near.mean(axis=0) - tip_b) if len(near) else unit(tip_a - tip_b)
    grasp = tip_b + TIP_IN_M * inward
    return xyz(tip_a, 0.0), xyz(grasp, 0.0), xyz(-inward, 0.0)
