"""Where to grasp the working end after `tuck_under`, read off the cloud: its last few
centimetres lie inside the loop, just past the near side, where the perceived skeleton often
stops short or wanders off, and a grasp at the skeleton's end closes on the near side too."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from knotlog.recorder.perception import components

if TYPE_CHECKING:
    from knotlog.recorder.memory import EndPlacement
    from knotlog.recorder.perception import RopeEstimate

Grasp = tuple[NDArray[np.float64], NDArray[np.float64]]  # a point, and the rope's direction

# The tucked end lies a few centimetres from the near side: jaws opened the full 5 cm
# close on both strands, and carrying the near side along undoes the tuck.
END_APERTURE_M = 0.03
EXPLAINED_M = 0.008  # cloud points this close to the skeleton are explained by it
TAIL_LINK_M = 0.008  # neighbouring points of one unexplained tail are this close
TAIL_SEED_M = 0.015  # a tail starts this close to the skeleton's working end
# Shorter unexplained bits are the rope's rounded end, or a tip the skeleton nearly reached.
MIN_TAIL_M = 0.03
MAX_TAIL_M = 0.06  # a tucked tail is short: do not follow the footprint farther than this
TIP_BACK_M = 0.011  # grasp this far behind the tip (as 0.985 of the rope does)


def working_end_grasp(rope: RopeEstimate, points: NDArray[np.float32]) -> Grasp:
    """Grasp point and rope direction at the working end, as the cloud shows it.

    After tuck_under the end's last few centimetres lie just past the near side's crossing
    and the skeleton often stops at that crossing, leaving the tucked tail unexplained; a
    grasp there closes on the near side as well. So follow any unexplained part of the
    footprint that leaves the skeleton's working end, and grasp just behind its tip."""
    default = rope.point_at(0.985), rope.tangent_at(0.985)
    cloud = np.asarray(points, dtype=np.float64)
    if len(cloud) == 0:
        return default
    skel = rope.skeleton_in_world
    d_skel = np.min(np.linalg.norm(cloud[:, None, :2] - skel[None, :, :2], axis=2), axis=1)
    free = cloud[d_skel > EXPLAINED_M]
    end = skel[-1]
    if len(free) == 0:
        return default
    reach_all = np.linalg.norm(free[:, :2] - end[:2], axis=1)
    free = free[reach_all < MAX_TAIL_M]
    seed = np.linalg.norm(free[:, :2] - end[:2], axis=1) < TAIL_SEED_M
    group = components(free[:, :2], TAIL_LINK_M)
    inside = np.isin(group, group[seed])
    tail = free[inside]
    if len(tail) == 0:
        return default
    reach = np.linalg.norm(tail[:, :2] - end[:2], axis=1)
    if float(reach.max()) < MIN_TAIL_M:
        return default
    tip = tail[int(np.argmax(reach))]
    direction = np.zeros(3)
    direction[:2] = (tip[:2] - end[:2]) / float(reach.max())
    grasp = tip.copy()
    grasp[:2] -= TIP_BACK_M * direction[:2]
    return grasp, direction


LOOP_CLEAR_M = 0.012  # footprint this far inside the loop's strands is not the loop
INSIDE_LINK_M = 0.008  # neighbouring points of one strand inside the loop are this close
MIN_INSIDE_M = 0.02  # a shorter bit inside the loop is a speck or a strand's edge
# The jaws open END_APERTURE_M wide: a grasp this clear of the loop closes on the end alone.
MIN_CLEARANCE_M = 0.5 * END_APERTURE_M + 0.003
STANDING_CLEAR_M = 0.05  # a strand inside the loop this close to the standing end is it
AXIS_REACH_M = 0.02  # the end's direction is fitted to the points this close to the grasp
UNTRACED_REACH_M = 0.08  # an untraced tucked tip lies this close to the skeleton's end


def grasp_inside(
    loop: NDArray[np.float64], points: NDArray[np.float32], standing: NDArray[np.float64]
) -> Grasp | None:
    """Where to grasp the tucked end inside the loop, as the cloud shows it, and its
    direction; None if no part of the footprint lies clear inside the loop.

    tuck_under leaves the end's last centimetres inside the loop, past the near side.
    The skeleton often stops at (or wanders off at) that crossing, so take the footprint
    itself: of what lies inside the loop's outline and clear of its strands, grasp where
    it is farthest from them, so the jaws close on the end and on no loop strand."""
    flat = _flat(points)
    outline = loop[:, :2]
    if len(flat) == 0 or len(outline) < 4:
        return None
    keep = _inside(flat, outline)
    return _clearest_strand(flat, keep, outline, standing)


def grasp_untraced(rope: RopeEstimate, points: NDArray[np.float32]) -> Grasp | None:
    """The same, for an end the skeleton did not trace: footprint near the skeleton's
    working end that no part of the skeleton explains, grasped where it is clearest of
    the skeleton's strands."""
    flat = _flat(points)
    skeleton = rope.skeleton_in_world[:, :2]
    if len(flat) == 0:
        return None
    keep = np.linalg.norm(flat - rope.ends_in_world[1, :2], axis=1) < UNTRACED_REACH_M
    return _clearest_strand(flat, keep, skeleton, rope.ends_in_world[0])


def _flat(points: NDArray[np.float32]) -> NDArray[np.float64]:
    """The cloud's footprint on the table, one point per millimetre cell."""
    return np.unique(np.round(np.asarray(points, dtype=np.float64)[:, :2], 3), axis=0)


def _clearest_strand(
    flat: NDArray[np.float64],
    keep: NDArray[np.bool_],
    strands: NDArray[np.float64],
    standing: NDArray[np.float64],
) -> Grasp | None:
    """Of the kept footprint points clear of `strands`, the strand piece (not the
    standing end) with a point farthest from them: that point and the piece's direction."""
    clearance = np.min(np.linalg.norm(flat[:, None, :] - strands[None, :, :], axis=2), axis=1)
    keep = keep & (clearance > LOOP_CLEAR_M)
    candidates, candidate_clearance = flat[keep], clearance[keep]
    best: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
    labels = components(candidates, INSIDE_LINK_M)
    for label in np.unique(labels):
        group = np.flatnonzero(labels == label)
        pts = candidates[group]
        if float(np.linalg.norm(np.ptp(pts, axis=0))) < MIN_INSIDE_M:
            continue
        if float(np.min(np.linalg.norm(pts - standing[:2], axis=1))) < STANDING_CLEAR_M:
            continue  # the standing end, lying across the loop: not the end to carry
        i = int(np.argmax(candidate_clearance[group]))
        if best is None or candidate_clearance[group][i] > best[0]:
            best = (float(candidate_clearance[group][i]), pts[i], pts)
    if best is None or best[0] < MIN_CLEARANCE_M:
        return None
    _, centre, pts = best
    local = pts[np.linalg.norm(pts - centre, axis=1) < AXIS_REACH_M]
    # The strand's direction: the main axis of its points around the grasp.
    _, _, axes = np.linalg.svd(local - local.mean(axis=0), full_matrices=False)
    grasp = np.zeros(3)
    grasp[:2] = local.mean(axis=0)
    direction = np.zeros(3)
    direction[:2] = axes[0]
    return grasp, direction


def _inside(xy: NDArray[np.float64], polygon: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Even-odd rule: which points lie inside the closed polygon."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    x, y = xy[:, 0:1], xy[:, 1:2]
    straddles = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1]
        )
    return np.asarray(np.sum(straddles & (x < x_cross), axis=1) % 2 == 1)


SNAP_REACH_M = 0.025  # the tip is looked for this far around where it was laid
SNAP_BAND_M = 0.007  # and this close to the line it was laid along
# The jaws hold the link centres within 1.3 cm of the tool point along the rope and within
# half the opening across it. Centred on the tip, they reach the last link's centre (1 cm
# behind it) and nothing farther back, where the strand the end was tucked under lies;
# opened 2 cm, nothing more than 1 cm to the side.
REMEMBERED_BACK_M = 0.0
REMEMBERED_APERTURE_M = 0.02


def grasp_remembered(placement: EndPlacement, points: NDArray[np.float32]) -> Grasp | None:
    """Where to grasp the working end that the robot itself laid down: its tip snapped to
    the cloud (the footprint farthest along the heading it was laid with, near the line it
    was laid along), and just behind it, jaws across that heading; None if the cloud shows
    no rope there.

    Read off the cloud alone, a tucked end lying within 2 cm of the strand it was tucked
    under looks like part of that strand; the robot knows better, since it put it there."""
    # An end the footprint shows near where the tip was laid: the end, and the way it
    # points now (the last link turns as the jaws open, and the near side drags it).
    found = rope_ends_near(points, placement.tip_xy)
    if found:
        tip, pointing = found[0]
        return _at_tip(tip, pointing)
    flat = _flat(points)
    heading = np.asarray(placement.heading_xy, dtype=np.float64)
    laid = np.asarray(placement.point_in_world[:2], dtype=np.float64)
    if len(flat) == 0:
        return None
    rel = flat - laid
    along = rel @ heading
    across = rel @ np.array([-heading[1], heading[0]])
    near = (np.abs(across) <= SNAP_BAND_M) & (along >= -SNAP_REACH_M)
    near &= along <= placement.tip_ahead_m + SNAP_REACH_M
    if not np.any(near):
        return None
    # The tip: the farthest footprint along the heading that is connected to the rope
    # where it was laid (so a strand lying farther ahead is not taken for it).
    candidates = flat[near]
    labels = components(candidates, INSIDE_LINK_M)
    start = int(np.argmin(np.linalg.norm(candidates - laid, axis=1)))
    piece = candidates[labels == labels[start]]
    return _at_tip(piece[int(np.argmax((piece - laid) @ heading))], heading)


def _at_tip(tip: NDArray[np.float64], pointing: NDArray[np.float64]) -> Grasp:
    grasp = np.zeros(3)
    grasp[:2] = tip - REMEMBERED_BACK_M * pointing
    direction = np.zeros(3)
    direction[:2] = pointing
    return grasp, direction


END_REACH_M = 0.012  # a rope's end, in the footprint: within this of it lie few points
END_SPARSE = 0.7  # (at most this share of what a point in mid-strand sees)
END_ONE_SIDED = 0.25  # and their centroid behind it (at least this share of END_REACH_M)
END_CELL_M = 0.002  # the footprint is looked at on this grid
END_SEARCH_M = 0.04  # the end is looked for this far from where it was laid


def rope_ends_near(
    points: NDArray[np.float32], near_xy: NDArray[np.float64], reach_m: float = END_SEARCH_M
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Rope ends the footprint shows within `reach_m` of `near_xy`, nearest first: each
    its tip and the direction the rope runs out of it (from the rope behind the tip)."""
    cloud = np.asarray(points, dtype=np.float64)
    flat = np.unique(np.round(cloud[:, :2] / END_CELL_M) * END_CELL_M, axis=0)
    if len(flat) < 10:
        return []
    tree = cKDTree(flat)
    around = np.flatnonzero(np.linalg.norm(flat - near_xy, axis=1) <= reach_m + END_REACH_M)
    if len(around) == 0:
        return []
    # What a point in mid-strand sees: the median over the whole footprint.
    typical = float(np.median(tree.query_ball_point(flat, END_REACH_M, return_length=True)))
    neighbours = tree.query_ball_point(flat[around], END_REACH_M)
    count = np.array([len(n) for n in neighbours])
    centroid = np.array([flat[n].mean(axis=0) for n in neighbours])
    behind = np.linalg.norm(centroid - flat[around], axis=1)
    tip_like = (count <= END_SPARSE * typical) & (behind >= END_ONE_SIDED * END_REACH_M)
    tip_like &= np.linalg.norm(flat[around] - near_xy, axis=1) <= reach_m
    if not np.any(tip_like):
        return []
    cand, cand_behind, cand_centroid = around[tip_like], behind[tip_like], centroid[tip_like]
    groups = components(flat[cand], 2 * END_CELL_M + 1e-9)
    ends = []
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        # The most one-sided point of the group is the tip itself.
        best = members[int(np.argmax(cand_behind[members]))]
        tip = flat[cand[best]]
        direction = tip - cand_centroid[best]
        ends.append((tip, direction / max(float(np.linalg.norm(direction)), 1e-12)))
    ends.sort(key=lambda e: float(np.linalg.norm(e[0] - near_xy)))
    return ends
