"""The simulated world: rope physics, physical grasps, and clean teardown."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from recorder.executor import execute
from recorder.geometry import Pose
from recorder.rope import random_centreline
from recorder.trajectory import GripperTrajectory, StepPlan, Waypoint
from recorder.world import HOMES, World


def _straight(world: World) -> None:
    n = world.rope_params.n_links
    x = (np.arange(n) - (n - 1) / 2) * world.rope_params.link_length_m
    world.place_rope(np.stack([x, np.zeros(n), np.full(n, world.rope_params.radius_m)], axis=1))
    world.settle()


def _grasp_and_lift(at: np.ndarray, yaw: float = np.pi / 2) -> StepPlan:
    home = HOMES["right"]
    low = np.array([at[0], at[1], 0.006])
    waypoints = (
        Waypoint(0.0, home, False),
        Waypoint(0.8, Pose.top_down(low + [0, 0, 0.06], yaw), False),
        Waypoint(1.2, Pose.top_down(low, yaw), False),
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
