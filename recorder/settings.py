"""`EpisodeSettings`, what every episode runs with: the part of an episode's records that
imports nothing, so that the options of `simulate` and `record` show its defaults without
loading the simulator."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EpisodeSettings:
    noise: float = 0.45  # scales every per-step variation; 0 = nominal plans only
    depth_noise_m: float = 0.0  # depth noise std at 1 m (grows with depth squared)
    max_failures: int = 4
    max_steps: int = 14
