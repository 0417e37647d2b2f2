"""Pin the standing part with the left gripper; hang the working end up and lay it down
round a circle and across the standing part: one crossing, the working strand over (0 -> 1)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.camera import Workspace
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
from knotlog.recorder.primitives.frames import unit, xyz

PIN_FRACTION = 0.25
START_FRACTION = 0.30  # the loop begins here, just past the pin
RADIUS_M = 0.05
LIFT_S = 1.4  # hanging the free rope up above the loop's start
PAUSE_S = 0.4  # letting it stop swinging before it is laid (else the loop collapses)
LAY_S = 0.4  # per laid waypoint
EDGE_MARGIN_M = 0.05  # the laid end stays this far inside the camera's view
MAX_TURN = np.radians(50.0)  # how far the tail may turn off square to stay in view


class MakeLoop(Primitive):
    name = "make_loop"
    grippers = ("left", "right")
    crossings_expected = 0

    def plan(
        self, scene: Scene, memory: Memory, variation: Variation, rng: np.random.Generator
    ) -> Plan:
        rope = scene.rope
        pin, s0 = rope.point_at(PIN_FRACTION), rope.point_at(START_FRACTION)
        b = rope.point_at(0.985)
        u = unit(s0[:2] - rope.point_at(START_FRACTION - 0.1)[:2])
        v = np.array([-u[1], u[0]])
        if np.dot(v, s0[:2]) > 0:  # turn towards the table's centre, away from its edge
            v = -v
        r = RADIUS_M * (1.0 + 5.0 * variation.target_offset_m[0])
        centre = s0[:2] + r * v
        right = Motion("right", variation, rng)
        right.grasp_at(b, across(rope.tangent_at(0.985)))
        right.move(xyz(b[:2], 0.12), 0.4, jitter=False)
        # Hang the free rope above the loop's start, then lay it down: three quarters of a
        # turn, across the standing part and straight out, descending as fast as rope is laid.
        free = (0.985 - START_FRACTION) * rope.length_m
        # Hanging much higher than the free rope would lift the pinned part off the table.
        hang = free * (1.0 + 0.5 * (variation.height_scale - 1.0))
        right.move(xyz(s0[:2], hang), LIFT_S, jitter=False)
        if PAUSE_S > 0:
            right.move(xyz(s0[:2], hang), PAUSE_S, jitter=False)
        laid = 0.0
        for theta in np.linspace(np.pi / 4, 3 * np.pi / 2, 6):
            xy = centre + r * (np.sin(theta) * u - np.cos(theta) * v)
            laid = r * theta
            right.move(xyz(xy, max(hang - laid, 0.03)), LAY_S)
        cross = s0[:2] - r * u
        laid += r
        right.move(xyz(cross, hang - laid), LAY_S)
        tail = free - laid - 0.02
        w = _tail_direction(cross, -v, u, tail)
        right.move(xyz(cross + 0.5 * tail * w, 0.5 * (hang - laid)), LAY_S)
        right.move(xyz(cross + tail * w, GRASP_HEIGHT_M), 0.4)
        right.release(lift_m=0.1)

        left = Motion("left", variation, rng)
        left.grasp_at(pin, across(rope.tangent_at(PIN_FRACTION)))
        left.wait_until(right.time_s - 0.4)
        left.release()
        return Plan((left.go_home(), right.go_home()))

    def post_condition(self, before: RopeState, after: RopeState, plan: Plan) -> Outcome:
        if after.topology.sequence != "uo":
            return Outcome(False, "wrong_crossing")
        return Outcome(True, "ok")


def _tail_direction(
    cross: NDArray[np.float64], square: NDArray[np.float64], u: NDArray[np.float64], tail: float
) -> NDArray[np.float64]:
    """Direction to lay the tail from the crossing: square across the standing part unless
    its end would land outside the camera's view (the next planners must see the end);
    then turned towards the loop's side (+u) just enough to keep it in view, or as far as
    allowed."""

    def inside(direction: NDArray[np.float64]) -> float:
        end = cross + tail * direction
        ws = Workspace()
        x, y = float(end[0]), float(end[1])
        return min(x - ws.x_min, ws.x_max - x, y - ws.y_min, ws.y_max - y)

    if inside(square) >= EDGE_MARGIN_M:
        return square
    best, best_margin = square, inside(square)
    for angle in np.linspace(0.0, MAX_TURN, 11)[1:]:
        w = np.cos(angle) * square + np.sin(angle) * u
        margin = inside(w)
        if margin >= EDGE_MARGIN_M:
            return np.asarray(w, dtype=np.float64)
        if margin > best_margin:
            best, best_margin = w, margin
    return np.asarray(best, dtype=np.float64)
