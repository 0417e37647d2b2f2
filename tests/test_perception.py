"""Tests for recorder.perception on synthetic rope clouds with known centrelines.

Each cloud is what an overhead camera would see: the top half of a 5 mm tube around the
centreline, with under-strand points hidden beneath over strands removed, voxelised at 4 mm.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from knotlog.recorder.perception import RopeEstimate, RopeNotFound, estimate_rope
from knotlog.recorder.topology import analyse

Points = NDArray[np.float64]
RADIUS = 0.005
LENGTH = 0.9


def _resample(xy: Points, spacing: float) -> tuple[Points, Points]:
    """Points every `spacing` metres along a polyline, and their arc lengths."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], math.ceil(s[-1] / spacing) + 1)
    return np.column_stack([np.interp(t, s, xy[:, k]) for k in range(xy.shape[1])]), t


def _crossings(xy: Points, s: Points, min_arc: float = 0.03) -> list[tuple[float, float]]:
    """Arc lengths (s_first, s_second) of each self-crossing of a densely sampled curve."""
    close = cKDTree(xy).query_pairs(0.0015, output_type="ndarray")
    close = close[np.abs(s[close[:, 0]] - s[close[:, 1]]) > min_arc]
    found: list[tuple[float, float]] = []
    for i, j in sorted(close.tolist(), key=lambda ij: np.sum((xy[ij[0]] - xy[ij[1]]) ** 2)):
        a, b = sorted((s[i], s[j]))
        if all(abs(a - fa) > min_arc or abs(b - fb) > min_arc for fa, fb in found):
            found.append((a, b))
    return sorted(found)


def make_centreline(xy: Points, over_first: tuple[bool, ...] = ()) -> Points:
    """Scale a planar curve to the rope length and lift over-strands by one diameter.

    `over_first[k]` says whether, at the k-th crossing (by arc length of its first pass),
    the first pass is the one on top. The lift has a 1 cm plateau and 2 cm cosine ramps.
    """
    xy = xy - xy.mean(axis=0)
    xy *= LENGTH / np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))
    xy, s = _resample(xy, 0.001)
    z = np.full(len(xy), RADIUS)
    found = _crossings(xy, s)
    assert len(found) == len(over_first), f"curve has {len(found)} crossings"
    for (a, b), first_on_top in zip(found, over_first, strict=True):
        d = np.abs(s - (a if first_on_top else b))
        ramp = np.clip((0.03 - d) / 0.02, 0.0, 1.0)
        z = np.maximum(z, RADIUS + 2 * RADIUS * 0.5 * (1 - np.cos(np.pi * ramp)))
    return np.column_stack([xy, z])


def visible_cloud(centre: Points, rng: np.random.Generator | None = None) -> Points:
    """The 4 mm voxel cloud an overhead camera would see of a tube around `centre`."""
    centre, s = _resample(centre, 0.001)
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    side = np.column_stack([-tangent[:, 1], tangent[:, 0], np.zeros(len(centre))])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    up = np.cross(tangent, side)
    angle = np.linspace(0.0, np.pi, 25)
    ring = np.cos(angle)[None, :, None] * side[:, None] + np.sin(angle)[None, :, None] * up[:, None]
    surface = (centre[:, None] + RADIUS * ring).reshape(-1, 3)
    owner = np.repeat(s, len(angle))
    # Hidden: inside another part of the tube's footprint and below that part's top surface.
    tree = cKDTree(centre[:, :2])
    hidden = np.zeros(len(surface), dtype=bool)
    for k, near in enumerate(tree.query_ball_point(surface[:, :2], RADIUS)):
        other = [j for j in near if abs(s[j] - owner[k]) > 3 * RADIUS]
        if other:
            rho2 = np.sum((centre[other, :2] - surface[k, :2]) ** 2, axis=1)
            top = centre[other, 2] + np.sqrt(np.maximum(RADIUS**2 - rho2, 0.0))
            hidden[k] = bool(np.any(top > surface[k, 2] + 1e-4))
    points = surface[~hidden]
    if rng is not None:
        points = points + rng.normal(0.0, 0.001, points.shape)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(cloud.voxel_down_sample(0.004).points)


def trochoid(loops: int) -> Points:
    """Curve with `loops` curls in a row, each closing with one crossing."""
    t = np.linspace(-0.75 * np.pi, (2 * loops - 2 + 0.75) * np.pi, 2000)
    return np.column_stack([0.6 * t - np.sin(t), -np.cos(t)])


def _hermite(p0: Points, t0: Points, p1: Points, t1: Points, n: int = 200) -> Points:
    h = np.linspace(0.0, 1.0, n)[:, None]
    return (
        (2 * h**3 - 3 * h**2 + 1) * p0
        + (h**3 - 2 * h**2 + h) * t0
        + (-2 * h**3 + 3 * h**2) * p1
        + (h**3 - h**2) * t1
    )


def open_trefoil() -> Points:
    """Overhand-knot shadow: a trefoil cut open at one lobe, its tails led outwards."""
    t = np.linspace(np.pi / 3 + 0.5, np.pi / 3 + 2 * np.pi - 0.5, 2000)
    xy = np.column_stack([np.sin(t) + 2 * np.sin(2 * t), np.cos(t) - 2 * np.cos(2 * t)])
    tails = []
    for end, inner in ((xy[0], xy[1]), (xy[-1], xy[-2])):
        heading = (end - inner) / np.linalg.norm(end - inner)
        out = end / np.linalg.norm(end)
        far = end + 2.5 * (out + 0.6 * heading)
        tails.append(_hermite(end, 3.0 * heading, far, 2.0 * out)[1:])
    return np.vstack([tails[0][::-1], xy, tails[1]])


def u_shape() -> Points:
    a = np.linspace(0.0, np.pi, 300)
    bend = np.column_stack([0.1 * np.cos(a), 0.1 * np.sin(a)])
    leg = np.linspace(-0.3, 0.0, 300)[:-1]
    right = np.column_stack([np.full_like(leg, 0.1), leg])
    left = np.column_stack([np.full_like(leg, -0.1), leg[::-1]])
    return np.vstack([right, bend[1:], left])


SHAPES: dict[str, tuple[Points, tuple[bool, ...]]] = {
    "straight": (np.column_stack([np.linspace(-1, 1, 100), np.zeros(100)]), ()),
    "u": (u_shape(), ()),
    "loop": (trochoid(1), (True,)),
    "loop_under": (trochoid(1), (False,)),
    "two_crossings": (trochoid(2), (True, False)),
    "overhand": (open_trefoil(), (True, False, True)),
}


def rigid(points: Points, angle: float, shift: tuple[float, float]) -> Points:
    """Rotate about z and shift in the table plane."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(points @ rot.T + [shift[0], shift[1], 0.0])


def true_arc(centre: Points, skeleton: Points) -> tuple[Points, Points, Points]:
    """Arc length along the true curve of each skeleton point.

    Where strands overlap in xy the nearest true point is ambiguous, so each point takes,
    among the true points within 12 mm, the one that best continues from the previous."""
    dense, s = _resample(centre, 0.001)
    tree = cKDTree(dense[:, :2])
    arc = np.zeros(len(skeleton))
    for i, p in enumerate(skeleton):
        cand = np.asarray(tree.query_ball_point(p[:2], 0.012), dtype=np.intp)
        if len(cand) == 0:
            cand = np.array([tree.query(p[:2])[1]])
        off = np.linalg.norm(dense[cand, :2] - p[:2], axis=1)
        cost = off if i == 0 else np.abs(s[cand] - arc[i - 1] - 0.01) + 10 * off
        arc[i] = s[cand[np.argmin(cost)]]
    return arc, dense, s


def assert_follows(est: RopeEstimate, centre: Points) -> None:
    skeleton = est.skeleton_in_world
    top = centre + [0.0, 0.0, RADIUS]  # the skeleton runs along the visible top surface
    dense_top, _ = _resample(top, 0.001)
    dist, _ = cKDTree(dense_top).query(skeleton)
    assert dist.mean() < 0.01, f"mean distance {dist.mean():.4f} m"
    for tip in (top[0], top[-1]):
        assert np.linalg.norm(est.ends_in_world - tip, axis=1).min() < 0.02
    arc, _, s = true_arc(centre, skeleton)
    if arc[-1] < arc[0]:
        arc = arc[::-1]
    assert np.diff(arc).min() > -0.005, "skeleton order goes backwards along the rope"
    assert est.length_m == pytest.approx(s[-1], rel=0.05)
    spacing = np.linalg.norm(np.diff(skeleton, axis=0), axis=1)
    assert np.all((spacing > 0.005) & (spacing < 0.015))
    assert est.coverage > 0.95


MOTIONS = [(0.0, (0.0, 0.0)), (2.2, (0.12, -0.05)), (4.1, (-0.08, 0.1))]


@pytest.mark.parametrize("motion", MOTIONS, ids=["identity", "moved-1", "moved-2"])
@pytest.mark.parametrize("name", list(SHAPES))
def test_skeleton_follows_the_rope(name: str, motion: tuple[float, tuple[float, float]]) -> None:
    centre = rigid(make_centreline(*SHAPES[name]), *motion)
    assert_follows(estimate_rope(visible_cloud(centre)), centre)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("name", ["loop_under", "two_crossings", "overhand"])
def test_random_rigid_motions_and_jitter(name: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    motion = rng.uniform(0.0, 2 * math.pi), tuple(rng.uniform(-0.15, 0.15, 2))
    centre = rigid(make_centreline(*SHAPES[name]), *motion)
    assert_follows(estimate_rope(visible_cloud(centre, rng)), centre)


@pytest.mark.parametrize("name", ["loop", "loop_under", "two_crossings", "overhand"])
def test_over_strand_is_higher_at_each_crossing(name: str) -> None:
    xy, over_first = SHAPES[name]
    centre = make_centreline(xy, over_first)
    skeleton = estimate_rope(visible_cloud(centre)).skeleton_in_world
    arc, dense, s = true_arc(centre, skeleton)
    for first, second in _crossings(dense[:, :2], s):
        z_first = skeleton[np.argmin(np.abs(arc - first)), 2]
        z_second = skeleton[np.argmin(np.abs(arc - second)), 2]
        first_on_top = np.interp(first, s, dense[:, 2]) > np.interp(second, s, dense[:, 2])
        # The over strand's visible top is ~1 cm above the under strand's (hidden) one.
        assert (z_first - z_second) * (1 if first_on_top else -1) > 0.005


def test_straight_rope_skeleton_and_helpers() -> None:
    centre = make_centreline(*SHAPES["straight"])
    est = estimate_rope(visible_cloud(centre))
    assert est.skeleton_in_world.shape[1] == 3
    assert est.ends_in_world[0, 0] < est.ends_in_world[1, 0]  # first end: smaller x
    np.testing.assert_allclose(est.point_at(0.5), [0.0, 0.0, 2 * RADIUS], atol=0.005)
    np.testing.assert_allclose(est.point_at(0.0), est.ends_in_world[0])
    np.testing.assert_allclose(est.point_at(2.0), est.ends_in_world[1])  # clamped
    np.testing.assert_allclose(est.tangent_at(0.3), [1.0, 0.0, 0.0], atol=0.05)
    assert est.fraction_of([0.2, 0.0, 0.01]) == pytest.approx((0.2 + 0.45) / 0.9, abs=0.02)
    back = est.reversed()
    np.testing.assert_allclose(back.skeleton_in_world, est.skeleton_in_world[::-1])
    assert (back.length_m, back.coverage) == (est.length_m, est.coverage)
    np.testing.assert_allclose(back.tangent_at(0.3), [-1.0, 0.0, 0.0], atol=0.05)
    assert back.fraction_of([0.2, 0.0, 0.01]) == pytest.approx(1 - est.fraction_of([0.2, 0, 0.01]))
    assert not est.skeleton_in_world.flags.writeable


def test_fraction_of_tells_over_from_under_at_a_crossing() -> None:
    centre = make_centreline(*SHAPES["loop"])
    est = estimate_rope(visible_cloud(centre))
    dense, s = _resample(centre, 0.001)
    crossing = dense[np.searchsorted(s, _crossings(dense[:, :2], s)[0][0]), :2]
    over = est.fraction_of(np.append(crossing, 0.03))
    under = est.fraction_of(np.append(crossing, 0.0))
    assert abs(over - under) > 0.2  # two different passes, far apart along the rope
    assert est.point_at(over)[2] > est.point_at(under)[2] + 0.005


def test_same_answer_for_any_point_order() -> None:
    cloud = visible_cloud(make_centreline(*SHAPES["overhand"]))
    shuffled = np.random.default_rng(3).permutation(cloud)
    a, b = estimate_rope(cloud), estimate_rope(shuffled)
    np.testing.assert_array_equal(a.skeleton_in_world, b.skeleton_in_world)


def test_points_above_the_rope_are_ignored() -> None:
    centre = make_centreline(*SHAPES["u"])
    cloud = visible_cloud(centre)
    gripper = np.random.default_rng(0).uniform([-0.05, -0.05, 0.2], [0.05, 0.05, 0.3], (500, 3))
    est = estimate_rope(np.vstack([cloud, gripper]))
    assert_follows(est, centre)
    assert est.skeleton_in_world[:, 2].max() < 0.06


def test_no_rope_raises() -> None:
    with pytest.raises(RopeNotFound, match="points"):
        estimate_rope(np.zeros((0, 3)))
    with pytest.raises(RopeNotFound, match="points"):
        estimate_rope(np.random.default_rng(0).uniform(-0.01, 0.01, (10, 3)))
    blob = np.random.default_rng(1).uniform([0, 0, 0.005], [0.02, 0.02, 0.01], (200, 3))
    with pytest.raises(RopeNotFound):
        estimate_rope(blob)  # plenty of points, but nothing rope-like in length
    with pytest.raises(RopeNotFound):
        estimate_rope(np.random.default_rng(2).uniform([0, 0, 0.1], [0.5, 0.5, 0.2], (500, 3)))


def test_coverage_reports_what_the_skeleton_misses() -> None:
    centre = make_centreline(*SHAPES["straight"])
    cloud = visible_cloud(centre)
    # A T: a second piece butting onto the rope's middle. One rope cannot explain both.
    other = visible_cloud(rigid(centre, math.pi / 2, (0.0, 0.46)))
    est = estimate_rope(np.vstack([cloud, other[other[:, 1] < 0.3]]))
    assert est.coverage < 0.85
    assert estimate_rope(cloud).coverage > 0.99


def test_rope_estimate_validates_its_skeleton() -> None:
    with pytest.raises(ValueError):
        RopeEstimate(np.zeros((1, 3)), 0.0)
    with pytest.raises(ValueError):
        RopeEstimate(np.zeros((5, 2)), 0.0)


@pytest.mark.parametrize("first_on_top", [True, False], ids=["tip-under", "tip-over"])
def test_a_tip_ending_just_past_a_crossing_still_crosses(first_on_top: bool) -> None:
    """A tip tucked under (or laid over) a strand and ending a centimetre beyond it leaves
    a crossing with three arms: the strand runs through, the tip is carried on across."""
    full = make_centreline(*SHAPES["loop"][:1], (first_on_top,))
    dense, s = _resample(full, 0.001)
    ((_, second),) = _crossings(dense[:, :2], s)
    centre = dense[s <= second + 0.012]
    est = estimate_rope(visible_cloud(centre))
    assert est.coverage > 0.95
    from_start = np.linalg.norm(est.ends_in_world[0, :2] - centre[0, :2]) < 0.03
    seen = analyse(est.skeleton_in_world if from_start else est.skeleton_in_world[::-1])
    # The first pass on top leaves the tip, the second pass, underneath: "ou".
    assert seen.sequence == ("ou" if first_on_top else "uo")
