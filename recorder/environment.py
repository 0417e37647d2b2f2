"""The environment a policy acts in: a world with one rope, two grippers and the overhead
camera. It shows the robot pictures, runs its plans, and holds the physical truth that
only the judge reads (`rope_state`, on which each primitive's post-condition is judged).
Everything random is drawn from the episode's seed, so the same seed gives the same rope
and the same camera noise in any process."""

from __future__ import annotations

from dataclasses import dataclass
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder import camera as cam
from knotlog.recorder.executor import StepTrace, execute
from knotlog.recorder.primitives import RopeState
from knotlog.recorder.rope import random_centreline
from knotlog.recorder.settings import EpisodeSettings
from knotlog.recorder.topology import analyse
from knotlog.recorder.trajectory import StepPlan
from knotlog.recorder.world import World

ROPE_HALF_EXTENT_M = (0.45, 0.33)  # fresh ropes are drawn inside this part of the table


@dataclass(frozen=True)
class Observation:
    """One picture: the scene cloud (world frame, table removed), and the images when
    they were asked for."""

    log_time_ns: int
    points_in_world: NDArray[np.float32]
    frame: cam.RGBDFrame | None


class Environment:
    """A fresh rope for the episode `seed`, settled on the table (a context manager)."""

    def __init__(self, seed: int, settings: EpisodeSettings) -> None:
        self.seed, self.settings = seed, settings
        # Three streams (scene, plan, camera), as `knotlog.recorder.policy` derives its own plan
        # stream: stream 1 is the policy's, which the environment never draws from.
        scene_seed, _, camera_seed = np.random.SeedSequence(seed).spawn(3)
        self._scene_rng = np.random.default_rng(scene_seed)
        self._camera_rng = np.random.default_rng(camera_seed)
        self.camera = cam.Camera.overhead()
        self.world = World()
        self._standing_link: int | None = None

    def __enter__(self) -> Environment:
        world = self.world.__enter__()
        centres = random_centreline(
            self._scene_rng, world.rope_params, half_extent_m=ROPE_HALF_EXTENT_M
        )
        world.place_rope(centres)
        world.settle()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.world.__exit__(exc_type, exc, tb)

    @property
    def time_ns(self) -> int:
        return self.world.time_ns

    def look(self, *, images: bool = False) -> Observation:
        frame = cam.render(
            self.world.client_id,
            self.camera,
            depth_noise_m=self.settings.depth_noise_m,
            rng=self._camera_rng,
            log_time_ns=self.world.time_ns,
        )
        points = cam.scene_cloud(frame, self.camera)
        return Observation(self.world.time_ns, points, frame if images else None)

    def execute(self, plan: StepPlan) -> StepTrace:
        """Run the plan; every gripper opens at its end and the rope settles."""
        return execute(self.world, plan)

    def rope_links(self) -> NDArray[np.float64]:
        """Link centres in the simulator's order: physical truth, for the judge only."""
        assert self.world.rope is not None
        return self.world.rope.link_positions()

    def follow_standing_end(self, standing_end_xy: NDArray[np.float64]) -> None:
        """Tell the judge which physical end the robot treats as the standing end (the
        link end nearer the one it saw there first); later calls change nothing."""
        if self._standing_link is None:
            links = self.rope_links()
            d = np.linalg.norm(links[[0, -1], :2] - standing_end_xy[:2], axis=1)
            self._standing_link = 0 if d[0] <= d[1] else -1

    def rope_state(self) -> RopeState:
        """The rope as physics has it, walked from the robot's standing end."""
        assert self._standing_link is not None, "follow_standing_end first"
        links = self.rope_links()
        oriented = links if self._standing_link == 0 else links[::-1]
        return RopeState(oriented, analyse(oriented))
