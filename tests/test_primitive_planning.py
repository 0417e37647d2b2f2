"""Planners read the scene cloud: tighten finds the tails' tips, pass_through finds the
tucked end inside the loop, both from the footprint alone."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.perception import RopeEstimate
from knotlog.recorder.primitives import Scene
from knotlog.recorder.primitives.footprint_loop import footprint_loop
from knotlog.recorder.primitives.tighten import footprint_tips
from knotlog.recorder.primitives.tucked_end import END_APERTURE_M, grasp_inside
from knotlog.recorder.topology import analyse

Points = NDArray[np.float64]


def footprint(curve: Points, *, radius_m: float = 0.005, spacing_m: float = 0.003) -> Points:
    """Cloud points covering a rope of this radius lying along `curve` (x, y), on a grid."""
    lo, hi = curve.min(axis=0) - radius_m, curve.max(axis=0) + radius_m
    gx, gy = np.meshgrid(*(np.arange(a, b, spacing_m) for a, b in zip(lo, hi, strict=True)))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    dense = _densify(curve, spacing_m / 3)
    d = np.min(np.linalg.norm(grid[:, None, :] - dense[None, :, :], axis=2), axis=1)
    flat = grid[d <= radius_m]
    return np.column_stack([flat, np.full(len(flat), 0.008)])


def _densify(curve: Points, step_m: float) -> Points:
    out = [curve[0]]
    for a, b in itertools.pairwise(curve):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
        out.extend(a + (b - a) * (i / n) for i in range(1, n + 1))
    return np.asarray(out)


def trefoil_xy(n: int = 200) -> Points:
    t = np.linspace(0.1, 2 * np.pi - 0.1, n)
    return 0.06 * np.column_stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t)])


def test_tighten_takes_the_tails_tips_not_the_bends_of_the_knot() -> None:
    curve = trefoil_xy()
    cloud = footprint(curve)
    z = -0.01 * np.sin(3 * np.linspace(0.1, 2 * np.pi - 0.1, len(curve)))
    skeleton = np.column_stack([curve, z])
    rope = RopeEstimate(skeleton, 1.0)
    scene = Scene(cloud.astype(np.float32), rope, analyse(skeleton))
    tips = footprint_tips(scene)[:2]
    for tip in tips:
        nearest_end = min(float(np.linalg.norm(tip - e)) for e in curve[[0, -1]])
        assert nearest_end < 0.01, (tip, curve[[0, -1]])
    assert np.linalg.norm(tips[0] - tips[1]) > 0.02


def test_the_tucked_end_is_grasped_inside_the_loop_clear_of_its_strands() -> None:
    angle = np.linspace(0.0, 2 * np.pi, 80)
    loop = 0.05 * np.column_stack([np.cos(angle), np.sin(angle)])
    # The end comes in under the near side (at x = 0.05) and lies 4 cm into the loop.
    end = np.column_stack([np.linspace(0.08, 0.01, 30), np.zeros(30)])
    cloud = np.vstack([footprint(loop), footprint(end)])
    standing = np.array([-0.3, -0.3, 0.0])
    grasp = grasp_inside(np.column_stack([loop, np.zeros(len(loop))]), cloud, standing)
    assert grasp is not None
    point, direction = grasp
    assert abs(point[1]) < 0.004 and 0.005 < point[0] < 0.04, point  # on the end
    clearance = float(np.min(np.linalg.norm(loop - point[:2], axis=1)))
    assert clearance > END_APERTURE_M / 2, "the open jaws must not reach a loop strand"
    assert abs(direction[0]) > 0.95  # jaws across the end: its direction is along x


def test_no_grasp_is_made_up_when_nothing_lies_inside_the_loop() -> None:
    angle = np.linspace(0.0, 2 * np.pi, 80)
    loop = 0.05 * np.column_stack([np.cos(angle), np.sin(angle)])
    cloud = footprint(loop)
    assert grasp_inside(np.column_stack([loop, np.zeros(80)]), cloud, np.zeros(3)) is None


def test_the_loop_is_read_off_the_footprint_where_the_skeleton_misses_it() -> None:
    angle = np.linspace(0.0, 2 * np.pi, 80)
    ring = 0.05 * np.column_stack([np.cos(angle), np.sin(angle)])
    end = np.column_stack([np.linspace(0.08, 0.01, 30), np.zeros(30)])  # tucked, 4 cm in
    standing = np.column_stack([np.linspace(-0.05, -0.25, 40), np.linspace(0.0, -0.1, 40)])
    cloud = np.vstack([footprint(ring), footprint(end), footprint(standing)])
    loop = footprint_loop(cloud.astype(np.float32), np.array([-0.25, -0.1, 0.0]))
    assert loop is not None
    assert np.linalg.norm(loop.centre_xy) < 0.006, loop.centre_xy
    radius = np.linalg.norm(loop.points[:, :2], axis=1)
    assert np.all(np.abs(radius - 0.05) < 0.006), "the loop follows the rope round the hole"
    grasp = grasp_inside(loop.points, cloud, np.array([-0.25, -0.1, 0.0]))
    assert grasp is not None and 0.005 < grasp[0][0] < 0.04, "the end inside it is grasped"
    assert footprint_loop(footprint(standing).astype(np.float32), np.zeros(3)) is None


def test_straighten_takes_the_working_end_by_its_tip_when_the_skeleton_cannot_be_trusted() -> None:
    from knotlog.recorder.memory import Memory
    from knotlog.recorder.primitives import REGISTRY, Variation

    t = np.linspace(0.0, 1.0, 120)
    curve = np.column_stack([-0.3 + 0.5 * t, 0.05 * np.sin(4 * t)])  # standing end at x = -0.3
    cloud = footprint(curve).astype(np.float32)
    # A skeleton that explains a third of the footprint: a tangle perception only half read.
    partial = np.column_stack([curve[:40], np.full(40, 0.008)])
    scene = Scene(cloud, RopeEstimate(partial, 0.17, coverage=0.33), analyse(partial))
    memory = Memory(standing_end_xy=(-0.3, 0.0), rope_length_m=0.5)
    assert not scene.readable(memory)
    plan = REGISTRY["straighten"].plan(scene, memory, Variation.nominal(), np.random.default_rng(0))
    (right,) = plan.trajectories
    grasp = next(np.asarray(w.pose.position) for w in right.waypoints if w.closed)
    assert np.linalg.norm(grasp[:2] - curve[-1]) < 0.02, (grasp, curve[-1])
