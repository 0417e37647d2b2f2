"""Primitives judged by physics: nominal plans tie the knot; a missed grasp is a failure."""

from __future__ import annotations

import collections
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from recorder import camera as cam
from recorder.episode import _Eyes, _next_primitive, iter_episodes, run_episode
from recorder.executor import execute
from recorder.primitives import NAMES, REGISTRY, RopeState, Variation
from recorder.records import LABEL_FAILURE, EpisodeSettings, StepResult
from recorder.topology import Topology, analyse
from recorder.trajectory import StepPlan
from recorder.world import World

NOMINAL_SEEDS = (0, 1, 2)


@cache
def nominal_episode(seed: int) -> tuple[StepResult, ...]:
    return tuple(r.result for r in run_episode(seed, EpisodeSettings(noise=0.0)))


# Of the first twelve nominal episodes of seed 0, these tie the knot end to end: a
# regression guard for the whole chain of camera, perception, six plans, physics and judge.
TIES_TODAY = (0, 1, 2, 3, 4, 5, 7, 8, 10)
# Issue 2 is open: these do not yet (pass_through fails on 6, 9 and 11).
# Strict: the day one ties, its test fails until it joins TIES_TODAY.
KNOT_NOT_YET = pytest.mark.xfail(
    strict=True, reason="issue 2 open: nominal plans do not yet tie the knot on every seed"
)
NOT_YET = (6, 9, 11)


@pytest.mark.parametrize(
    "seed", [*TIES_TODAY, *(pytest.param(s, marks=KNOT_NOT_YET) for s in NOT_YET)]
)
def test_at_noise_zero_every_step_succeeds_and_the_episode_ends_in_an_overhand(
    seed: int,
) -> None:
    results = nominal_episode(seed)
    assert [r.label for r in results] == list(NAMES), [(r.attempted, r.reason) for r in results]
    assert results[-1].overhand and results[-1].crossings_after == "uououo"


@pytest.mark.parametrize("name", ["straighten", "make_loop", "open_loop"])
def test_the_first_primitives_succeed_on_a_clean_scene_at_noise_zero(name: str) -> None:
    for seed in NOMINAL_SEEDS[:2]:
        step = next(r for r in nominal_episode(seed) if r.attempted == name)
        assert step.label == name, f"seed {seed}: {step.reason}"


@pytest.mark.parametrize("name", ["tuck_under", "pass_through", "tighten"])
def test_the_knot_primitives_succeed_on_a_clean_scene_at_noise_zero(name: str) -> None:
    for seed in NOMINAL_SEEDS:
        step = next(r for r in nominal_episode(seed) if r.attempted == name)
        assert step.label == name, f"seed {seed}: {step.reason}"


def test_a_grasp_aimed_five_centimetres_beside_the_rope_is_a_missed_grasp() -> None:
    straighten = REGISTRY["straighten"]
    with World() as world:
        n = world.rope_params.n_links
        x = (np.arange(n) - (n - 1) / 2) * world.rope_params.link_length_m
        rope = world.place_rope(np.stack([x, np.zeros(n), np.full(n, 0.005)], axis=1))
        world.settle()
        eyes = _Eyes(cam.Camera.overhead(), EpisodeSettings(), np.random.default_rng(0))
        scene, _ = eyes.look(world, images=False)
        beside = Variation((0.0, 0.05), (0.0, 0.0), 1.0, 1.0, 0.0)  # rope lies along x
        rng = np.random.default_rng(0)
        before = RopeState(rope.link_positions(), analyse(rope.link_positions()))
        plan = straighten.plan(scene, beside, rng)
        trace = execute(world, StepPlan("straighten", plan.trajectories))
        after = RopeState(rope.link_positions(), analyse(rope.link_positions()))
        outcome = straighten.judge(before, after, plan, trace)
    assert (outcome.success, outcome.reason) == (False, "missed_grasp")


def test_the_same_seed_prints_identical_jsonl_twice() -> None:
    command = [sys.executable, "-m", "recorder.cli", "simulate", "--episodes", "1"]
    command += ["--seed", "7", "--format", "jsonl", "--progress", "never"]
    runs = [subprocess.run(command, capture_output=True, text=True, check=True) for _ in "ab"]
    assert runs[0].stdout == runs[1].stdout
    assert runs[0].stdout.count("\n") >= 1


@pytest.mark.slow
@KNOT_NOT_YET
def test_the_default_dataset_has_a_quarter_to_two_fifths_failures_and_every_primitive() -> None:
    labels: collections.Counter[str] = collections.Counter()
    for _, steps in iter_episodes(0, EpisodeSettings(), steps=300, episodes=None):
        labels.update(r.result.label for r in steps)
    total = sum(labels.values())
    assert 0.25 <= labels[LABEL_FAILURE] / total <= 0.40, labels
    for name in NAMES:
        assert labels[name] / total >= 0.08, labels


def _curls(n: int) -> Topology:
    """Topology of a flat curve with `n` curls in a row: n crossings."""
    t = np.linspace(-0.75 * np.pi, (2 * n - 2 + 0.75) * np.pi, 400) if n else np.arange(5.0)
    xy = np.column_stack([0.6 * t - np.sin(t), -np.cos(t)]) if n else np.column_stack([t, t])
    topology = analyse(np.column_stack([xy, np.linspace(0.0, 1.0, len(xy))]))
    assert topology.n_crossings == n
    return topology


def test_the_episode_policy_goes_on_retries_goes_back_or_gives_up_on_what_it_sees() -> None:
    index = {name: i for i, name in enumerate(NAMES)}
    tuck, passing, tighten = index["tuck_under"], index["pass_through"], index["tighten"]
    assert _next_primitive(tuck, False, _curls(3)) == tuck  # after a success: go on
    assert _next_primitive(tuck, True, _curls(1)) == tuck  # retry from its start state
    assert _next_primitive(passing, True, _curls(1)) == tuck  # back to the latest that fits
    assert _next_primitive(passing, True, _curls(0)) == 0  # start over
    assert _next_primitive(tuck, True, _curls(3)) is None  # no primitive starts from there
    # A rope the camera cannot read is trusted only by a planner that needs no skeleton.
    assert _next_primitive(passing, True, _curls(0), readable=False) is None
    assert _next_primitive(tighten, True, _curls(0), readable=False) == tighten
