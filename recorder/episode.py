"""One knot-tying episode: a fresh rope, then primitives in sequence until the knot is
tied, too many steps fail, or the step limit is reached. Everything random is drawn from
the episode's seed, so an episode is the same whichever process runs it."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from recorder import camera as cam
from recorder import perception
from recorder.exceptions import PlanningError
from recorder.executor import execute
from recorder.primitives import SEQUENCE, RopeState, Scene, Variation
from recorder.records import LABEL_FAILURE, EpisodeSettings, StepRecord, StepResult
from recorder.rope import random_centreline
from recorder.topology import Topology, analyse
from recorder.trajectory import StepPlan
from recorder.world import World

EPISODES_PER_BASE_SEED = 100_000
MIN_COVERAGE = 0.9  # of the footprint explained by the skeleton, to trust what is seen
MIN_LENGTH_SEEN = 0.85  # of the rope's first-seen length
MAX_BLIND_RETRIES = 1  # retries on a rope the camera cannot read (see _next_primitive)


def episode_seed(base_seed: int, index: int) -> int:
    return base_seed * EPISODES_PER_BASE_SEED + index


class _Eyes:
    """The robot's view: camera, perception, and which end it treats as the standing end.

    The standing end is chosen once (the end nearer world -x) and then followed from
    picture to picture, so planners never need the simulator's link order."""

    def __init__(self, camera: cam.Camera, settings: EpisodeSettings, rng: np.random.Generator):
        self.camera, self.settings, self.rng = camera, settings, rng
        self.standing_xy: NDArray[np.float64] | None = None
        self.rope_length_m: float | None = None  # as first seen: the fresh rope is untangled

    def look(self, world: World, *, images: bool) -> tuple[Scene, cam.RGBDFrame | None]:
        frame = cam.render(
            world.client_id,
            self.camera,
            depth_noise_m=self.settings.depth_noise_m,
            rng=self.rng,
            log_time_ns=world.time_ns,
        )
        points = cam.scene_cloud(frame, self.camera)
        rope = perception.estimate_rope(points)
        ends = rope.ends_in_world[:, :2]
        if self.standing_xy is None:
            first_is_standing = ends[0, 0] <= ends[1, 0]
        else:
            d = np.linalg.norm(ends - self.standing_xy, axis=1)
            first_is_standing = bool(d[0] <= d[1])
        if not first_is_standing:
            rope = rope.reversed()
        self.standing_xy = rope.ends_in_world[0, :2].copy()
        if self.rope_length_m is None:
            self.rope_length_m = rope.length_m
        scene = Scene(points, rope, analyse(rope.skeleton_in_world))
        return scene, (frame if images else None)

    def readable(self, scene: Scene) -> bool:
        """Whether the skeleton explains what the camera sees: it covers nearly all of the
        rope's footprint and is nearly as long as the rope was in the first picture."""
        length = self.rope_length_m or scene.rope.length_m
        return (
            scene.rope.coverage >= MIN_COVERAGE and scene.rope.length_m >= MIN_LENGTH_SEEN * length
        )


def _next_primitive(
    progress: int, last_failed: bool, perceived: Topology, *, readable: bool = True
) -> int | None:
    """The primitive to try next, or None when the rope is in no state a primitive starts
    from. The sequence moves on after a success. After a failure the robot goes back to
    the latest primitive of the sequence (up to the failed one) that starts from the
    crossings it sees: it retries the failed one, starts over from `straighten` when the
    rope shows no crossing, and gives up when it sees no such state, or when it cannot
    read the rope well enough to trust what it sees (a tangle it only partly traced) and
    the failed primitive needs to (all but `tighten`)."""
    if not last_failed:
        return progress
    if not readable:
        # Only a primitive that plans from the footprint alone can act on a tangle the
        # camera cannot read: a knot that was pulled on is pulled on again.
        return progress if not SEQUENCE[progress].needs_skeleton else None
    if perceived.n_crossings == SEQUENCE[progress].crossings_expected:
        return progress
    if perceived.n_crossings == 0:
        return 0  # lay the rope out again before the next loop
    for index in range(progress - 1, 0, -1):
        if SEQUENCE[index].crossings_expected == perceived.n_crossings:
            return index
    return None


def run_episode(
    seed: int, settings: EpisodeSettings, *, images: bool = False
) -> Iterator[StepRecord]:
    """Yield each finished step of the episode with this seed."""
    scene_rng, plan_rng, camera_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )
    with World() as world:
        rope = world.place_rope(
            random_centreline(scene_rng, world.rope_params, half_extent_m=(0.45, 0.33))
        )
        world.settle()
        eyes = _Eyes(cam.Camera.overhead(), settings, camera_rng)
        standing_link: int | None = None
        progress, failures, last_failed, blind_retries = 0, 0, False, 0
        for step in range(settings.max_steps):
            start_ns = world.time_ns
            try:
                scene, frame = eyes.look(world, images=images)
            except perception.RopeNotFound:
                return
            if standing_link is None:
                links = rope.link_positions()
                d0 = np.linalg.norm(links[0, :2] - scene.rope.ends_in_world[0, :2])
                d1 = np.linalg.norm(links[-1, :2] - scene.rope.ends_in_world[0, :2])
                standing_link = 0 if d0 <= d1 else -1
            readable = eyes.readable(scene)
            if last_failed and not readable:
                blind_retries += 1  # acting on a rope it cannot read: once, not again
                if blind_retries > MAX_BLIND_RETRIES:
                    return
            index = _next_primitive(progress, last_failed, scene.topology, readable=readable)
            if index is None:
                return  # tangled in a way no primitive starts from: the episode ends here
            primitive = SEQUENCE[index]
            variation = (
                Variation.draw(plan_rng, settings.noise)
                if settings.noise > 0
                else Variation.nominal()
            )
            before = _rope_state(rope.link_positions(), standing_link)
            try:
                plan = primitive.plan(scene, variation, plan_rng)
            except PlanningError:
                return  # nothing the robot can see to act on: the episode ends here
            trace = execute(world, StepPlan(primitive.name, plan.trajectories))
            after = _rope_state(rope.link_positions(), standing_link)
            outcome = primitive.judge(before, after, plan, trace)
            yield StepRecord(
                result=StepResult(
                    episode=seed,
                    step=step,
                    attempted=primitive.name,
                    label=primitive.name if outcome.success else LABEL_FAILURE,
                    reason=outcome.reason,
                    crossings_before=before.topology.sequence,
                    crossings_after=after.topology.sequence,
                    overhand=after.topology.overhand,
                    start_time_ns=start_ns,
                    end_time_ns=world.time_ns,
                ),
                scene_points_in_world=scene.points_in_world,
                gripper_samples=tuple(trace.gripper_samples),
                rope_samples=tuple(trace.rope_samples),
                rgb=frame.rgb if frame is not None else None,
                depth_m=frame.depth_m if frame is not None else None,
            )
            last_failed = not outcome.success
            if outcome.success:
                progress = index + 1
                if progress == len(SEQUENCE):
                    return
            else:
                progress = index
                failures += 1
                if failures >= settings.max_failures:
                    return


def _rope_state(links: NDArray[np.float64], standing_link: int) -> RopeState:
    """Ground truth for the judge, walked from the end the robot treats as standing."""
    oriented = links if standing_link == 0 else links[::-1]
    return RopeState(oriented, analyse(oriented))


def iter_episodes(
    base_seed: int,
    settings: EpisodeSettings,
    *,
    steps: int | None,
    episodes: int | None,
    images: bool = False,
) -> Iterator[tuple[int, Iterator[StepRecord]]]:
    """Episodes in seed order, until `episodes` ran or they hold at least `steps` steps."""
    total = 0
    for index in itertools.count():
        if (episodes is not None and index >= episodes) or (steps is not None and total >= steps):
            return
        seed = episode_seed(base_seed, index)
        counted: list[int] = []

        def counting(seed: int = seed, counted: list[int] = counted) -> Iterator[StepRecord]:
            for record in run_episode(seed, settings, images=images):
                counted.append(1)
                yield record

        yield seed, counting()
        total += len(counted)
