"""A second policy for tests: the scripted robot, except that its first step aims every
grasp 5 cm off the rope, into the clearest direction the cloud shows, so the step fails
with a missed grasp by construction (not by the luck of a chaotic episode)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from knotlog.recorder.episode import run_episode
from knotlog.recorder.log.recording import RecordConfig, episode_header, episode_path
from knotlog.recorder.log.writer import EpisodeWriter
from knotlog.recorder.policy import Action, ScriptedPolicy, Stop, step_rng
from knotlog.recorder.settings import EpisodeSettings

MISAIM_M = 0.05
CLEAR_M = 0.03  # no rope this close to where the jaws close


class MisaimingPolicy(ScriptedPolicy):
    """ScriptedPolicy whose step 0 grasps MISAIM_M beside the rope."""

    def act(self, step: int, points_in_world: NDArray[np.float32]) -> Action | Stop:
        action = super().act(step, points_in_world)
        if isinstance(action, Stop) or step != 0:
            return action
        grasps = [
            np.asarray(w.pose.position)
            for t in action.plan.trajectories
            for w in t.waypoints
            if w.closed
        ]
        cloud = np.asarray(points_in_world, dtype=np.float64)[:, :2]
        best, clearance = (0.0, 0.0), -1.0
        for angle in np.linspace(0.0, 2 * np.pi, 16, endpoint=False):
            offset = MISAIM_M * np.array([np.cos(angle), np.sin(angle)])
            d = min(float(np.min(np.linalg.norm(cloud - (g[:2] + offset), axis=1))) for g in grasps)
            if d > clearance:
                best, clearance = (float(offset[0]), float(offset[1])), d
        assert clearance >= CLEAR_M, "no clear place beside the rope to misaim into"
        variation = replace(action.variation, grasp_offset_m=best)
        plan = action.primitive.plan(action.scene, self.memory, variation, step_rng(self.seed, 0))
        return replace(action, variation=variation, plan=plan)


def record_misaimed_episode(out: Path, *, index: int = 0, max_steps: int = 2) -> Path:
    """Record episode `index` of base seed 0 with the misaiming policy into `out`."""
    settings = EpisodeSettings(max_steps=max_steps)
    config = RecordConfig(out=out, base_seed=0, settings=settings, fsync=False)
    header = episode_header(config, index)
    path = episode_path(config, header.seed)
    out.mkdir(parents=True, exist_ok=True)
    with EpisodeWriter(path, header=header, fsync=False) as writer:
        policy = MisaimingPolicy(header.seed, settings)
        for record in run_episode(header.seed, settings, policy=policy):
            writer.write_step(record)
    return path
