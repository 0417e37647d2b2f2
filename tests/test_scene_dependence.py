"""Failure is a property of the scene, not of the plan alone: one planned trajectory,
replayed on slightly different copies of the scene it was planned on, succeeds on some
and fails on others, for every primitive. (Were a plan's label fixed by the plan, the
classifier would not need the scene: trajectory shape context would be pointless.)"""

from __future__ import annotations

import collections

import numpy as np
import pybullet as pb
import pytest

from knotlog.recorder.environment import Environment
from knotlog.recorder.policy import ScriptedPolicy, Stop
from knotlog.recorder.primitives import NAMES
from knotlog.recorder.settings import EpisodeSettings

# The rope is displaced by a smooth random field with this standard deviation (metres)
# before the replay, then settled; larger displacements are tried until both labels show.
DISPLACEMENTS_M = (0.004, 0.008, 0.015, 0.025)
REPLAYS = 6  # per displacement


def _displace(env: Environment, rng: np.random.Generator, sigma_m: float) -> None:
    """Move every link by a smooth random offset in the table plane (a few sinusoids along
    the rope), keep it on the table, and let it settle."""
    rope = env.world.rope
    assert rope is not None
    n = len(rope.body_ids)
    s = np.linspace(0.0, 1.0, n)[:, None]
    offset = np.zeros((n, 2))
    for k in (1, 2, 3):
        offset += rng.normal(0.0, sigma_m / k, size=2) * np.sin(np.pi * k * s + rng.uniform(0, 6.3))
    cid = env.world.client_id
    for body, d in zip(rope.body_ids, offset, strict=True):
        position, orientation = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
        moved = [position[0] + d[0], position[1] + d[1], position[2]]
        pb.resetBasePositionAndOrientation(body, moved, orientation, physicsClientId=cid)
        pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
    env.world.settle()


def labels_of_replays(seed: int, name: str) -> collections.Counter[str]:
    """Run the nominal episode `seed` up to the first attempt of `name`, plan it once, then
    replay that one plan on displaced copies of the scene; the labels it got."""
    settings = EpisodeSettings(noise=0.0)
    policy = ScriptedPolicy(seed, settings)
    labels: collections.Counter[str] = collections.Counter()
    with Environment(seed, settings) as env:
        for step in range(settings.max_steps):
            action = policy.act(step, env.look().points_in_world)
            if isinstance(action, Stop):
                pytest.skip(f"episode {seed} stopped ({action.reason}) before {name}")
            assert policy.memory.standing_end_xy is not None
            env.follow_standing_end(np.asarray(policy.memory.standing_end_xy))
            if action.primitive.name == name:
                break
            before = env.rope_state()
            trace = env.execute(action.step_plan())
            policy.learn(
                action, action.primitive.judge(before, env.rope_state(), action.plan, trace).success
            )
        else:
            pytest.skip(f"episode {seed} never attempted {name}")
        saved = pb.saveState(physicsClientId=env.world.client_id)
        rng = np.random.default_rng(seed)
        for sigma in DISPLACEMENTS_M:
            for _ in range(REPLAYS):
                pb.restoreState(stateId=saved, physicsClientId=env.world.client_id)
                _displace(env, rng, sigma)
                before = env.rope_state()
                trace = env.execute(action.step_plan())
                outcome = action.primitive.judge(before, env.rope_state(), action.plan, trace)
                labels[name if outcome.success else "failure"] += 1
            if len(labels) == 2:
                return labels
    return labels


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_one_plan_replayed_on_perturbed_scenes_gets_both_labels(name: str) -> None:
    found: collections.Counter[str] = collections.Counter()
    for seed in range(3):  # the first nominal episode that reaches the primitive
        try:
            found = labels_of_replays(seed, name)
        except pytest.skip.Exception:
            continue
        break
    assert set(found) == {name, "failure"}, found
