"""Grasp both tails and pull them apart: the knot must hold and the rope must lengthen."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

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
MAX_HEIGHT_M = 0.06  # the rope's footprint: lifted grippers are above this
HOLD_IN_M = (0.015, 0.03)  # a tail is held this far in from its tip


class Tighten(Primitive):
    name = "tighten"
    grippers = ("left", "right")
    crossings_expected = 3
    needs_skeleton = False  # it holds the footprint's tips

    def plan(self, scene: Scene, variation: Variation, rng: np.random.Generator) -> Plan:
        # The tails are the footprint's two tips (the points farthest apart): a skeleton
        # read only partly through the knot can end inside it, where no tail is.
        pts = np.asarray(scene.points_in_world, dtype=np.float64)
        flat = pts[pts[:, 2] <= MAX_HEIGHT_M, :2]
        knot = flat.mean(axis=0)
        tip_a = flat[int(np.argmax(np.linalg.norm(flat - knot, axis=1)))]
        tip_b = flat[int(np.argmax(np.linalg.norm(flat - tip_a, axis=1)))]
        standing = scene.rope.point_at(0.0)[:2]
        if np.linalg.norm(tip_b - standing) < np.linalg.norm(tip_a - standing):
            tip_a, tip_b = tip_b, tip_a
        motions = []
        for name, tip in (("left", tip_a), ("right", tip_b)):
            p = _held_point(flat, tip)
            out = unit(p - knot)
            m = Motion(name, variation, rng)
            m.grasp_at(xyz(p, 0.0), across(unit(tip - p)))
            pull = PULL_M * variation.height_scale
            m.move(xyz(p + pull * out, 0.012), 1.2)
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


def _held_point(flat: NDArray[np.float64], tip: NDArray[np.float64]) -> NDArray[np.float64]:
    """Where to hold the tail ending at `tip`: the footprint a little way in from it."""
    d = np.linalg.norm(flat - tip, axis=1)
    near = flat[(d >= HOLD_IN_M[0]) & (d <= HOLD_IN_M[1])]
    return np.asarray(near.mean(axis=0) if len(near) else tip, dtype=np.float64)
