"""Grasp both tails and pull them apart: the knot must hold and the rope must lengthen."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from knotlog.recorder.exceptions import PlanningError
from knotlog.recorder.memory import Memory
from knotlog.recorder.perception import components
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
from knotlog.recorder.world import HOMES

PULL_M = 0.07
PULL_S = 1.2
PULL_LIFT_M = 0.012  # tails end the pull just off the table
MIN_GAIN_M = 0.03
MAX_HEIGHT_M = 0.06  # the rope's footprint: lifted grippers are above this
HOLD_IN_M = (0.015, 0.03)  # a tail is held this far in from its tip
# A tail's tip, in the footprint: within TIP_REACH_M of it lie few points (the rope goes on
# one way only: at most TIP_SPARSE of what a typical footprint point sees) and their centroid
# sits well behind it (at least TIP_ONE_SIDED of TIP_REACH_M). A loop's far side, which the
# farthest-apart footprint points often are, has rope on both sides and fails both tests.
TIP_REACH_M = 0.03
TIP_SPARSE = 0.7
TIP_ONE_SIDED = 0.35
TIP_CLUSTER_M = 0.015  # tip-like points this close belong to the same tip
TIPS_APART_M = 0.05  # two groups nearer than this are one tail seen in pieces
TAIL_REACH_M = 0.045  # the footprint a tail's direction is read from
AWAY_WEIGHT = 1.0  # of "away from the other tip" against the tail's own direction


class Tighten(Primitive):
    name = "tighten"
    grippers = ("left", "right")
    crossings_expected = 3
    needs_skeleton = False  # it holds the footprint's tips

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        # The tails are found in the footprint, not at the skeleton's ends: a skeleton read
        # only partly through the knot can end inside it, where no tail is.
        tip_a, tip_b, flat = footprint_tips(scene, primitive=self.name)
        # Either hand may take either tail: each takes the nearer one, so that their paths
        # down to the rope do not cross (crossing grippers knock each other off the grasp).
        left_home, right_home = (np.asarray(HOMES[g].position[:2]) for g in ("left", "right"))
        straight = np.linalg.norm(tip_a - left_home) + np.linalg.norm(tip_b - right_home)
        swapped = np.linalg.norm(tip_b - left_home) + np.linalg.norm(tip_a - right_home)
        if swapped < straight:
            tip_a, tip_b = tip_b, tip_a
        motions = []
        for name, tip, other in (("left", tip_a, tip_b), ("right", tip_b, tip_a)):
            p = _held_point(flat, tip)
            # Along the tail draws it straight out of the knot rather than dragging the knot
            # sideways; away from the other tip makes sure the ends part even when both
            # tails leave the knot on the same side.
            tail = flat[np.linalg.norm(flat - tip, axis=1) <= TAIL_REACH_M]
            out = unit(unit(tip - tail.mean(axis=0)) + AWAY_WEIGHT * unit(tip - other))
            m = Motion(name, variation, rng)
            m.grasp_at(xyz(p, 0.0), across(unit(tip - p)))
            pull = PULL_M * variation.height_scale
            m.move(xyz(p + pull * out, PULL_LIFT_M), PULL_S)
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


def footprint_tips(
    scene: Scene, *, primitive: str = "tighten"
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The two tails' tips in the footprint of the rope lying on the table (see `_tips`),
    and that footprint (x, y); raises PlanningError when the cloud shows none."""
    pts = np.asarray(scene.points_in_world, dtype=np.float64)
    flat = pts[pts[:, 2] <= MAX_HEIGHT_M, :2]
    if len(flat) == 0:
        raise PlanningError(primitive, "no rope footprint to find the tails in")
    tip_a, tip_b = _tips(flat, scene)
    return tip_a, tip_b, flat


def _tips(
    flat: NDArray[np.float64], scene: Scene
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The two tails' tips: the two sparsest groups of tip-like footprint points (at least
    TIPS_APART_M apart), topped up from the perceived rope's ends when the footprint shows
    fewer than two."""
    tree = cKDTree(flat)
    neighbours = tree.query_ball_point(flat, TIP_REACH_M)
    count = np.array([len(n) for n in neighbours])
    behind = np.array(
        [np.linalg.norm(flat[n].mean(axis=0) - p) for n, p in zip(neighbours, flat, strict=True)]
    )
    tip_like = (count <= TIP_SPARSE * np.median(count)) & (behind >= TIP_ONE_SIDED * TIP_REACH_M)
    candidates = np.flatnonzero(tip_like)
    labels = components(flat[candidates], TIP_CLUSTER_M)
    groups = [candidates[labels == label].tolist() for label in np.unique(labels)]
    # Sparsest first: a tip sees about half a strand, while a tight bend (or a knot so
    # compact that the median point lies in it) can pass the tests with twice that.
    groups.sort(key=lambda g: (float(np.median(count[g])), -len(g)))
    tips: list[NDArray[np.float64]] = []
    for g in groups:
        # The group's most one-sided point is nearest the tip; snap to the tip itself.
        tip = _snap_tip(flat, flat[max(g, key=lambda i: behind[i])])
        if all(np.linalg.norm(tip - t) >= TIPS_APART_M for t in tips):
            tips.append(tip)
        if len(tips) == 2:
            break
    ends = [_snap_tip(flat, e[:2]) for e in scene.rope.ends_in_world]
    if not tips:
        return ends[0], ends[1]
    if len(tips) == 1:
        return tips[0], max(ends, key=lambda e: float(np.linalg.norm(e - tips[0])))
    return tips[0], tips[1]


def _snap_tip(flat: NDArray[np.float64], near_tip: NDArray[np.float64]) -> NDArray[np.float64]:
    """The footprint's outermost point near `near_tip`, along the way the rope ends there."""
    near = flat[np.linalg.norm(flat - near_tip, axis=1) <= TIP_REACH_M]
    if len(near) == 0:
        return np.asarray(near_tip, dtype=np.float64)
    outward = unit(near_tip - near.mean(axis=0))
    return np.asarray(near[int(np.argmax(near @ outward))], dtype=np.float64)


def _held_point(flat: NDArray[np.float64], tip: NDArray[np.float64]) -> NDArray[np.float64]:
    """Where to hold the tail ending at `tip`: the footprint a little way in from it."""
    d = np.linalg.norm(flat - tip, axis=1)
    near = flat[(d >= HOLD_IN_M[0]) & (d <= HOLD_IN_M[1])]
    return np.asarray(near.mean(axis=0) if len(near) else tip, dtype=np.float64)
