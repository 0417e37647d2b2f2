"""Tests for recorder.topology on hand-built rope curves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.typing import NDArray

from knotlog.recorder.topology import (
    analyse,
    crossing_sequence,
    crossings,
    is_overhand,
    is_trefoil_walk,
    remove_kinks,
    simplify,
)

Points = NDArray[np.float64]


def trefoil(n: int = 120, gap: float = 0.1, heights: str = "knot") -> Points:
    """Open trefoil, ~0.5 m across; ``heights='ramp'`` keeps its shadow but makes z monotone."""
    t = np.linspace(gap, 2 * np.pi - gap, n)
    x = 0.1 * (np.sin(t) + 2 * np.sin(2 * t))
    y = 0.1 * (np.cos(t) - 2 * np.cos(2 * t))
    z = -0.03 * np.sin(3 * t) if heights == "knot" else 0.01 * t
    return np.column_stack([x, y, z])


def curls(k: int) -> Points:
    """A rope with k separate loops; at each one the later strand is lifted over the earlier."""
    t = np.linspace(np.pi, (2 * k + 1) * np.pi, 60 * k)
    return np.column_stack([0.02 * t - 0.05 * np.sin(t), -0.05 * np.cos(t), 0.01 * np.sin(t)])


def with_tail_kink(points: Points) -> Points:
    """``points`` with a small loop (later strand over) added just past its last point."""
    kink = 0.3 * curls(1)
    return np.vstack([points, kink - kink[0] + points[-1] + np.array([0.005, 0.0, 0.0])])


def one_loop(later_over: bool = True) -> Points:
    lift = 0.02 if later_over else -0.02
    return np.array(
        [
            [0.0, 0.0, 0.0],
            [0.2, 0.0, 0.0],
            [0.2, 0.1, lift / 2],
            [0.1, 0.1, lift],
            [0.1, -0.1, lift],
        ]
    )


def rigid(points: Points, angle: float, shift: tuple[float, float, float]) -> Points:
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    moved: Points = points @ rot.T + np.asarray(shift)
    return moved


def random_rope(seed: int, n: int = 40) -> Points:
    steps: Points = np.random.default_rng(seed).normal(size=(n, 3)) * np.array([0.03, 0.03, 0.005])
    rope: Points = np.cumsum(steps, axis=0)
    return rope


def test_a_straight_rope_has_no_crossings() -> None:
    line = np.column_stack([np.linspace(0, 1, 20), np.zeros(20), np.zeros(20)])
    topo = analyse(line)
    assert topo.crossings == ()
    assert topo.sequence == ""
    assert topo.n_crossings == 0
    assert not topo.overhand


def test_one_loop_with_the_later_strand_lifted_reads_under_then_over() -> None:
    topo = analyse(one_loop(later_over=True))
    assert topo.sequence == "uo"
    (c,) = topo.crossings
    assert (c.segment_a, c.segment_b) == (0, 3)
    assert c.t_a == pytest.approx(0.5)
    assert c.t_b == pytest.approx(0.5)
    assert c.point_xy == pytest.approx((0.1, 0.0))
    assert not c.a_is_over
    assert c.height_gap_m == pytest.approx(0.02)
    assert c.s_a == pytest.approx(0.1)
    assert c.s_b == pytest.approx(0.2 + 2 * math.hypot(0.1, 0.01) + 0.1)


def test_one_loop_with_the_later_strand_underneath_reads_over_then_under() -> None:
    assert crossing_sequence(one_loop(later_over=False)) == "ou"


def test_a_crossing_through_a_shared_vertex_is_counted_once() -> None:
    # The last segment passes exactly through vertex 1, the end of segment 0 and start of 1.
    pts = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.2, 0.0, 0.0],
            [0.2, 0.1, 0.0],
            [0.1, 0.1, 0.02],
            [0.1, -0.1, 0.02],
        ]
    )
    (c,) = crossings(pts)
    assert (c.segment_a, c.t_a, c.segment_b) == (1, 0.0, 4)
    assert crossing_sequence(pts) == "uo"


def test_a_collinear_overlap_and_an_end_resting_on_the_rope_are_not_crossings() -> None:
    pts = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.2, 0.0, 0.0],
            [0.2, 0.05, 0.0],
            [0.05, 0.05, 0.0],
            [0.05, 0.0, 0.01],  # vertex resting on segment 0
            [0.15, 0.0, 0.01],  # then lying along segment 0
        ]
    )
    assert crossings(pts) == ()


def test_an_open_trefoil_has_three_alternating_crossings_and_is_an_overhand() -> None:
    topo = analyse(trefoil())
    assert topo.n_crossings == 3
    assert topo.sequence in {"uououo", "ououou"}
    assert topo.walk == (0, 1, 2, 0, 1, 2)
    assert topo.overhand
    assert [c.s_a for c in topo.crossings] == sorted(c.s_a for c in topo.crossings)
    for c in topo.crossings:
        assert c.segment_b >= c.segment_a + 2
        assert 0.0 <= c.s_a < c.s_b
        assert c.height_gap_m > 0.01


def test_the_reversed_trefoil_is_still_an_overhand_with_the_reversed_sequence() -> None:
    forward, backward = analyse(trefoil()), analyse(trefoil()[::-1])
    assert backward.sequence == forward.sequence[::-1]
    assert backward.overhand


def test_the_trefoil_shadow_with_one_strand_always_on_top_is_not_an_overhand() -> None:
    topo = analyse(trefoil(heights="ramp"))
    assert topo.n_crossings == 3
    assert topo.sequence == "uuuooo"
    assert not topo.overhand


def test_a_rope_with_two_separate_loops_is_not_an_overhand() -> None:
    topo = analyse(curls(2))
    assert topo.sequence == "uouo"
    assert not topo.overhand


def test_a_rope_with_three_separate_loops_is_not_an_overhand() -> None:
    topo = analyse(curls(3))
    assert topo.sequence == "uououo"  # the string rule alone is fooled ...
    assert is_overhand(topo.sequence)
    assert topo.walk == (0, 0, 1, 1, 2, 2)  # ... but every crossing is a kink
    assert not topo.overhand


def test_an_overhand_with_an_extra_kink_on_one_tail_is_still_an_overhand() -> None:
    plain, kinked = analyse(trefoil()), analyse(with_tail_kink(trefoil()))
    assert kinked.n_crossings == 4
    assert kinked.sequence == plain.sequence + "uo"
    assert kinked.walk == (0, 1, 2, 0, 1, 2, 3, 3)
    assert not is_overhand(kinked.sequence)  # the kink breaks the bare string pattern
    assert kinked.overhand
    assert analyse(with_tail_kink(trefoil())[::-1]).overhand


def test_a_kink_on_the_trefoil_shadow_does_not_make_it_an_overhand() -> None:
    assert not analyse(with_tail_kink(trefoil(heights="ramp"))).overhand


@pytest.mark.parametrize(
    ("walk", "seq", "core"),
    [
        ((), "", ((), "")),
        ((0, 0), "uo", ((), "")),
        ((0, 1, 1, 0), "uouo", ((), "")),  # a loop left empty once its kink is gone goes too
        ((0, 1, 2, 2, 0, 1), "uoouuo", ((0, 1, 0, 1), "uouo")),
    ],
)
def test_remove_kinks_drops_crossings_met_twice_in_a_row(
    walk: tuple[int, ...], seq: str, core: tuple[tuple[int, ...], str]
) -> None:
    assert remove_kinks(walk, seq) == core


def test_remove_kinks_rejects_a_walk_and_sequence_of_different_lengths() -> None:
    with pytest.raises(ValueError, match="same length"):
        remove_kinks((0, 0), "uou")


@pytest.mark.parametrize(
    ("walk", "seq", "expected"),
    [
        ((0, 1, 2, 0, 1, 2), "uououo", True),
        ((0, 1, 2, 0, 1, 2), "ououou", True),
        ((3, 3, 0, 1, 2, 0, 1, 2), "ouuououo", True),
        ((0, 1, 3, 3, 2, 0, 1, 2), "uoouuouo", True),  # a kink between trefoil crossings
        ((0, 1, 2, 0, 1, 2), "uuuooo", False),
        ((0, 0, 1, 1, 2, 2), "uououo", False),
        ((0, 1, 2, 2, 1, 0), "uououo", False),
        ((0, 1, 0, 2, 1, 2), "uououo", False),
        ((0, 1, 2, 3, 0, 1, 2, 3), "uouououo", False),
    ],
)
def test_is_trefoil_walk_needs_the_abcabc_pairing_and_alternation(
    walk: tuple[int, ...], seq: str, expected: bool
) -> None:
    assert is_trefoil_walk(walk, seq) is expected


@pytest.mark.parametrize(
    ("seq", "simple"),
    [("", ""), ("u", "u"), ("uuoouuoo", "uouo"), ("ouuuoooouo", "ououo"), ("uououo", "uououo")],
)
def test_simplify_collapses_runs_of_the_same_letter(seq: str, simple: str) -> None:
    assert simplify(seq) == simple


@pytest.mark.parametrize(
    ("seq", "expected"),
    [
        ("uououo", True),
        ("ououou", True),
        ("uuoouuoouuoo", True),
        ("oouuoouuoouu", True),
        ("uouo", False),
        ("", False),
        ("uouououo", False),
        ("uuuooo", False),
    ],
)
def test_is_overhand_matches_only_the_alternating_six_letter_pattern(
    seq: str, expected: bool
) -> None:
    assert is_overhand(seq) is expected


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_too_few_points_give_no_crossings(n: int) -> None:
    assert analyse(np.zeros((n, 3))).sequence == ""


@pytest.mark.parametrize("shape", [(5,), (5, 2), (5, 4), (2, 3, 3)])
def test_wrongly_shaped_points_raise_value_error(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        crossings(np.zeros(shape))


def test_non_finite_points_raise_value_error() -> None:
    pts = trefoil()
    pts[7, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        analyse(pts)


angles = st.floats(-math.pi, math.pi)
shifts = st.tuples(*[st.floats(-2.0, 2.0)] * 3)
seeds = st.integers(0, 2**32 - 1)


@given(angle=angles, shift=shifts)
def test_a_rigid_motion_leaves_the_trefoil_sequence_unchanged(
    angle: float, shift: tuple[float, float, float]
) -> None:
    assert crossing_sequence(rigid(trefoil(), angle, shift)) == crossing_sequence(trefoil())


@given(seed=seeds, angle=angles, shift=shifts)
def test_a_rigid_motion_leaves_any_rope_sequence_unchanged(
    seed: int, angle: float, shift: tuple[float, float, float]
) -> None:
    rope = random_rope(seed)
    assert crossing_sequence(rigid(rope, angle, shift)) == crossing_sequence(rope)


@given(seed=seeds)
def test_reversing_the_rope_reverses_its_sequence(seed: int) -> None:
    rope = random_rope(seed)
    forward, backward = analyse(rope), analyse(rope[::-1])
    assert backward.sequence == forward.sequence[::-1]
    assert backward.n_crossings == forward.n_crossings
    total = float(np.linalg.norm(np.diff(rope, axis=0), axis=1).sum())
    fwd = sorted((c.s_a, c.s_b) for c in forward.crossings)
    bwd = sorted((total - c.s_b, total - c.s_a) for c in backward.crossings)
    np.testing.assert_allclose(np.reshape(bwd, (-1, 2)), np.reshape(fwd, (-1, 2)), atol=1e-9)
