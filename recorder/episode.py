"""One knot-tying episode: a policy acting in an environment, step by step, each step
judged on the rope's physical state, until the policy stops or the step limit is reached.
Everything random is drawn from the episode's seed, so an episode is the same whichever
process runs it."""

from __future__ import annotations

import itertools
from collections.abc import Generator, Iterator

import numpy as np

from knotlog.recorder.environment import Environment
from knotlog.recorder.guard import GuardSpec, make_policy
from knotlog.recorder.policy import Policy, Stop
from knotlog.recorder.records import StepRecord, StepResult
from knotlog.recorder.settings import EpisodeSettings
from knotlog.schemas.labels import LABEL_FAILURE

EPISODES_PER_BASE_SEED = 100_000


def episode_seed(base_seed: int, index: int) -> int:
    return base_seed * EPISODES_PER_BASE_SEED + index


MAX_STEPS_REASON = "max_steps"  # the episode ran out of steps (EpisodeSettings.max_steps)


class EpisodeRun(Iterator[StepRecord]):
    """The finished steps of one episode, as they finish; once they are all out,
    `stop_reason` says why it ended (a `policy.STOP_REASONS` word or "max_steps")."""

    def __init__(self, steps: Generator[StepRecord, None, str]) -> None:
        self._steps = steps
        self.stop_reason: str | None = None

    def __iter__(self) -> EpisodeRun:
        return self

    def __next__(self) -> StepRecord:
        try:
            return next(self._steps)
        except StopIteration as done:
            self.stop_reason = done.value
            raise


def run_episode(
    seed: int,
    settings: EpisodeSettings,
    *,
    images: bool = False,
    policy: Policy | None = None,
    guard: GuardSpec | None = None,
) -> EpisodeRun:
    """Each finished step of the episode with this seed, acted by `policy` (by default
    the scripted one, guarded by `guard` when given) until it stops or
    `settings.max_steps` steps ran."""
    agent: Policy = policy if policy is not None else make_policy(seed, settings, guard)
    return EpisodeRun(_steps(seed, settings, agent, images=images))


def _steps(
    seed: int, settings: EpisodeSettings, agent: Policy, *, images: bool
) -> Generator[StepRecord, None, str]:
    with Environment(seed, settings) as env:
        for step in range(settings.max_steps):
            stop = agent.finished()
            if stop is not None:
                return stop.reason
            start_ns = env.time_ns
            observation = env.look(images=images)
            action = agent.act(step, observation.points_in_world)
            if isinstance(action, Stop):
                return action.reason
            assert agent.memory.standing_end_xy is not None
            env.follow_standing_end(np.asarray(agent.memory.standing_end_xy))
            before = env.rope_state()
            trace = env.execute(action.step_plan())
            after = env.rope_state()
            outcome = action.primitive.judge(before, after, action.plan, trace)
            agent.learn(action, outcome.success)
            frame = observation.frame
            yield StepRecord(
                result=StepResult(
                    episode=seed,
                    step=step,
                    attempted=action.primitive.name,
                    label=action.primitive.name if outcome.success else LABEL_FAILURE,
                    reason=outcome.reason,
                    crossings_before=before.topology.sequence,
                    crossings_after=after.topology.sequence,
                    overhand=after.topology.overhand,
                    start_time_ns=start_ns,
                    end_time_ns=env.time_ns,
                    guard=action.guard,
                ),
                scene_points_in_world=observation.points_in_world,
                gripper_samples=tuple(trace.gripper_samples),
                rope_samples=tuple(trace.rope_samples),
                rgb=frame.rgb if frame is not None else None,
                depth_m=frame.depth_m if frame is not None else None,
                plan=action.plan,
                variation=action.variation,
            )
        stop = agent.finished()
        return stop.reason if stop is not None else MAX_STEPS_REASON


def iter_episodes(
    base_seed: int,
    settings: EpisodeSettings,
    *,
    steps: int | None,
    episodes: int | None,
    images: bool = False,
    guard: GuardSpec | None = None,
) -> Iterator[tuple[int, Iterator[StepRecord]]]:
    """Episodes in seed order, until `episodes` ran or they hold at least `steps` steps."""
    total = 0
    for index in itertools.count():
        if (episodes is not None and index >= episodes) or (steps is not None and total >= steps):
            return
        seed = episode_seed(base_seed, index)
        counted: list[int] = []

        def counting(seed: int = seed, counted: list[int] = counted) -> Iterator[StepRecord]:
            for record in run_episode(seed, settings, images=images, guard=guard):
                counted.append(1)
                yield record

        yield seed, counting()
        total += len(counted)
