"""The simulated world: rope physics, physical grasps, and clean teardown."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from knotlog.recorder.executor import execute
from knotlog.recorder.geometry import Pose
from knotlog.recorder.rope import random_centreline
from knotlog.recorder.trajectory import GripperTrajectory, StepPlan, Waypoint
from knotlog.recorder.world import HOMES, World


def _straight(world: World) -> None:
    n = world.rope_params.n_links
    x = (np.arange(n) - (n - 1) / 2) * world.rope_params.link_length_m
    world.place_rope(np.stack([x, np.zeros(n), np.full(n, world.rope_params.radius_m)], axis=1))
    world.settle()


def _grasp_and_lift(
    at: np.ndarray, yaw: float = np.pi / 2, opening_m: float | None = None
) -> StepPlan:
    home = HOMES["right"]
    low = np.array([at[0], at[1], 0.006])
    waypoints = (
        Waypoint(0.0, home, False),
        Waypoint(0.8, Pose.top_down(low + [0, 0, 0.06], yaw), False, opening_m),
        Waypoint(1.2, Pose.top_down(low, yaw), False, opening_m),
        Waypoint(1.35, Pose.top_down(low, yaw), True),
        Waypoint(2.0, Pose.top_down(low + [0, 0, 0.1], yaw), True),
        Waypoint(2.2, Pose.top_down(low + [0, 0, 0.1], yaw), False),
    )
    return StepPlan("test", (GripperTrajectory("right", waypoints),))


def test_a_settled_rope_keeps_its_length_within_three_percent() -> None:
    with World() as world:
        rng = np.random.default_rng(3)
        world.place_rope(random_centreline(rng, world.rope_params, half_extent_m=(0.45, 0.33)))
        assert world.settle()
        assert world.rope is not None
        assert world.rope.stretch() < 0.03


def test_a_rope_stays_where_it_is_put() -> None:
    with World() as world:
        rng = np.random.default_rng(5)
        world.place_rope(random_centreline(rng, world.rope_params, half_extent_m=(0.45, 0.33)))
        world.settle()
        assert world.rope is not None
        before = world.rope.link_positions()
        world.step(480)
        moved = np.linalg.norm(world.rope.link_positions() - before, axis=1)
        assert moved.max() < 0.005


def test_closing_the_jaws_on_the_rope_holds_the_links_between_the_fingers() -> None:
    with World() as world:
        _straight(world)
        assert world.rope is not None
        trace = execute(world, _grasp_and_lift(world.rope.link_positions()[-1]))
        assert trace.grasps and trace.grasps[0][1], "the grasp should hold the end links"
        assert max(trace.grasps[0][1]) == world.rope_params.n_links - 1


def test_a_grasp_aimed_five_centimetres_beside_the_rope_holds_nothing() -> None:
    with World() as world:
        _straight(world)
        assert world.rope is not None
        beside = world.rope.link_positions()[20] + [0.0, 0.05, 0.0]
        trace = execute(world, _grasp_and_lift(beside))
        assert trace.missed_grasp


def test_jaws_opened_three_centimetres_hold_nothing_that_lies_two_beside_the_tool() -> None:
    # Jaws across the rope (yaw 0 puts the jaw axis along y, the rope along x): a rope
    # 1.8 cm off the tool point lies between fingers opened 5 cm, outside fingers opened 3.
    held = {}
    for opening in (None, 0.03):
        with World() as world:
            _straight(world)
            assert world.rope is not None
            beside = world.rope.link_positions()[20] + [0.0, 0.018, 0.0]
            trace = execute(world, _grasp_and_lift(beside, yaw=0.0, opening_m=opening))
            held[opening] = trace.grasps[0][1]
    assert held[None], "the widest jaws reach the rope"
    assert held[0.03] == (), "jaws opened 3 cm do not"


def test_a_motion_high_above_a_resting_rope_costs_no_physics_and_leaves_it_as_it_lay() -> None:
    home = HOMES["right"]
    above = Pose.top_down((0.0, 0.0, 0.2), 0.0)
    waypoints = tuple(
        Waypoint(t, pose, False) for t, pose in ((0.0, home), (1.0, above), (2.0, home))
    )
    plan = StepPlan("test", (GripperTrajectory("right", waypoints),))
    with World() as world:
        _straight(world)
        assert world.rope is not None
        before, start_ns = world.rope.link_positions(), world.time_ns
        ticks = []
        world_step = world.step
        world.step = lambda n=1: (ticks.append(n), world_step(n))[1]  # type: ignore[method-assign]
        trace = execute(world, plan)
        after = world.rope.link_positions()
    planned_ticks = int(np.ceil(plan.duration_s * 240))
    assert sum(ticks) < planned_ticks / 4, "only the closing settle check steps physics"
    assert np.allclose(before, after, atol=1e-5)
    assert world.time_ns - start_ns >= plan.duration_s * 1e9
    # The gripper still went where the plan says, sampled as always.
    right = [g for g in trace.gripper_samples if g.gripper == "right"]
    top = min(right, key=lambda g: abs(g.log_time_ns - start_ns - 1e9))
    assert np.allclose(top.pose.position, (0.0, 0.0, 0.2), atol=1e-3)


def test_worlds_run_one_after_another_without_leaking_bodies() -> None:
    counts = []
    for seed in range(3):
        with World() as world:
            rng = np.random.default_rng(seed)
            world.place_rope(random_centreline(rng, world.rope_params, half_extent_m=(0.45, 0.33)))
            world.place_rope(random_centreline(rng, world.rope_params, half_extent_m=(0.45, 0.33)))
            counts.append(world.body_count())
            client = world.client_id
        assert not pb.isConnected(physicsClientId=client)
    assert (
        counts[0] == counts[1] == counts[2] == 1 + 2 + world.rope_params.n_links
    )  # table, grippers, links
