"""Carry the tucked end across the loop and out over its far side: the overhand diagram
(2 -> 3 crossings, the end over)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.exceptions import PlanningError
from knotlog.recorder.memory import Memory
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
from knotlog.recorder.primitives.footprint_loop import footprint_loop
from knotlog.recorder.primitives.frames import unit, xyz
from knotlog.recorder.primitives.loop_geometry import first_loop
from knotlog.recorder.primitives.tucked_end import (
    END_APERTURE_M,
    REMEMBERED_APERTURE_M,
    REMEMBERED_BACK_M,
    grasp_inside,
    grasp_remembered,
    grasp_untraced,
    working_end_grasp,
)

CARRY_M = 0.08  # high enough that the trailing tail rides over the far side
EXIT_M = 0.07  # how far beyond the far side the end is laid


class PassThrough(Primitive):
    name = "pass_through"
    grippers = ("right",)
    crossings_expected = 2

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        rope = scene.rope
        # The skeleton often misses the tucked rope's crossing; the footprint shows the loop.
        loop = first_loop(rope.skeleton_in_world, scene.topology) or footprint_loop(
            scene.points_in_world, rope.ends_in_world[0]
        )
        if loop is None:
            raise PlanningError(self.name, "no loop in view")
        # Grasp the end alone: where the robot laid it (when the last step did), else
        # inside the loop, else where the skeleton did not trace it, else just behind the
        # skeleton's (or the footprint's) working end.
        remembered = memory.working_end
        known = remembered and grasp_remembered(remembered, scene.points_in_world)
        b, tangent = (
            known
            or grasp_inside(loop.points, scene.points_in_world, rope.ends_in_world[0])
            or grasp_untraced(rope, scene.points_in_world)
            or working_end_grasp(rope, scene.points_in_world)
        )
        aperture = REMEMBERED_APERTURE_M if known else END_APERTURE_M
        # The far side is the part of the loop straight across from the tucked end: the
        # first strand the cloud shows straight ahead of the end the robot laid, else the
        # far side it saw before the tuck, else the loop as seen now.
        # (Straight ahead the way the end was laid: the end's own direction, read off the
        # few centimetres of footprint at its tip, points less well across the loop.)
        ahead = (
            known
            and remembered
            and _strand_ahead(b, np.asarray(remembered.heading_xy), scene.points_in_world)
        )
        if ahead:
            r, out = ahead
        elif memory.far_side_xy is not None:
            r, out = _across_from(b, tangent, np.asarray(memory.far_side_xy), scene)
        else:
            r = loop.point_at(_far_fraction(loop.points, b))
            out = loop.outward(r)
        exit_xy = r[:2] + EXIT_M * out + np.asarray(variation.target_offset_m) * 0.5
        lift = CARRY_M * variation.height_scale
        m = Motion("right", variation, rng)
        m.grasp_at(b, across(tangent), aperture_m=aperture)
        m.move(xyz(b[:2], lift), 0.5, jitter=False)
        m.move(xyz(r[:2], lift), 0.8)
        m.move(xyz(exit_xy, 0.4 * lift), 0.6)
        m.move(xyz(exit_xy, GRASP_HEIGHT_M), 0.3, jitter=False)
        m.release()
        return Plan((m.go_home(),))

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if not after.topology.overhand:
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")


def _far_fraction(points: NDArray[np.float64], end: NDArray[np.float64]) -> float:
    """Fraction along the loop of its point farthest from the end, kept off both ends."""
    d = np.linalg.norm(points[:, :2] - end[:2], axis=1)
    return float(np.clip(np.argmax(d) / (len(points) - 1), 0.4, 0.85))


FAR_SNAP_M = 0.015  # the remembered far side is snapped to rope this close in the cloud


def _across_from(
    grasp: NDArray[np.float64],
    direction: NDArray[np.float64],
    far_side: NDArray[np.float64],
    scene: Scene,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The point of the remembered far side that the end reaches going straight ahead
    (along `direction`, turned to face the far side), snapped to the cloud, and the
    direction from the grasp to it (the way the end carries on out)."""
    ahead = np.asarray(direction[:2], dtype=np.float64)
    if float(np.dot(far_side.mean(axis=0) - grasp[:2], ahead)) < 0:
        ahead = -ahead
    rel = far_side - grasp[:2]
    along = rel @ ahead
    off = np.abs(rel @ np.array([-ahead[1], ahead[0]]))
    # Straight ahead, else the nearest to that line among the points ahead.
    score = np.where(along > 0, off, np.inf)
    i = int(np.argmin(score)) if np.isfinite(score).any() else int(np.argmax(along))
    r = far_side[i]
    cloud = np.asarray(scene.points_in_world, dtype=np.float64)[:, :2]
    d = np.linalg.norm(cloud - r, axis=1)
    if len(cloud) and float(d.min()) <= FAR_SNAP_M:
        r = cloud[d <= FAR_SNAP_M].mean(axis=0)
    out = unit(r - grasp[:2])
    return np.array([r[0], r[1], 0.0]), out


AHEAD_FROM_M = 0.015  # the strand ahead is looked for from this far past the end's tip
AHEAD_TO_M = 0.15  # to this far
AHEAD_BAND_M = 0.005  # cloud points this close to the line ahead are on it


def _strand_ahead(
    grasp: NDArray[np.float64], direction: NDArray[np.float64], points: NDArray[np.float32]
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The first rope the cloud shows straight ahead of the grasped end (along its
    direction, from just past its tip), and that direction; None if there is none near."""
    heading = np.asarray(direction[:2], dtype=np.float64)
    tip = grasp[:2] + REMEMBERED_BACK_M * heading
    cloud = np.asarray(points, dtype=np.float64)[:, :2]
    rel = cloud - tip
    along = rel @ heading
    off = np.abs(rel @ np.array([-heading[1], heading[0]]))
    on = (off <= AHEAD_BAND_M) & (along >= AHEAD_FROM_M) & (along <= AHEAD_TO_M)
    if not np.any(on):
        return None
    first = float(np.min(along[on]))
    # The strand's middle: the points on the line within a rope's width past its edge.
    width = on & (along <= first + 0.01)
    r = tip + float(np.mean(along[width])) * heading
    return np.array([r[0], r[1], 0.0]), heading
