"""Which episodes `knotlog record` keeps: the scheduler against `iter_episodes`' rule,
with workers finishing in any order, and the output folder's bookkeeping."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from knotlog.core.errors import KnotlogError
from knotlog.recorder.log import dataset
from knotlog.recorder.log.schedule import Schedule
from knotlog.schemas import topics


def prefix_rule(counts: list[int], steps: int) -> int:
    """`iter_episodes(steps=N)`: run episodes in order until they hold >= N steps."""
    total, index = 0, 0
    while total < steps:
        total += counts[index]
        index += 1
    return index - 1


def simulate(schedule: Schedule, counts: list[int], workers: int, rng: random.Random) -> set[int]:
    """Drive the schedule with fake workers that report steps and finish in random order;
    return the indices started."""
    running: dict[int, int] = {}  # index -> steps still to report
    started: set[int] = set()
    while schedule.last_index() is None:
        while len(running) < workers and (index := schedule.next_index()) is not None:
            assert index not in started
            started.add(index)
            running[index] = counts[index]
        assert running, "stuck: nothing running and nothing settled"
        index = rng.choice(sorted(running))
        if running[index]:
            running[index] -= 1
            schedule.step(index)
        else:
            del running[index]
            schedule.finish(index, counts[index])
    return started


@settings(max_examples=300, deadline=None)
@given(
    counts=st.lists(st.integers(0, 6), min_size=30, max_size=30),
    steps=st.integers(1, 40),
    workers=st.integers(1, 5),
    seed=st.integers(0, 2**32),
    done=st.sets(st.integers(0, 29), max_size=8),
)
def test_the_steps_prefix_is_iter_episodes_whatever_the_order_of_completion(
    counts: list[int], steps: int, workers: int, seed: int, done: set[int]
) -> None:
    counts += [99] * 30  # the prefix ends within the first 30; speculation may go past
    schedule = Schedule(steps=steps, episodes=None, finished={i: counts[i] for i in done})
    started = simulate(schedule, counts, workers, random.Random(seed))
    last = schedule.last_index()
    assert last == prefix_rule(counts, steps)
    assert not started & done  # finished episodes are never recorded again
    assert set(range(last + 1)) <= started | done


def test_episodes_are_exactly_the_first_n() -> None:
    schedule = Schedule(steps=None, episodes=3, finished={1: 4, 5: 2})
    assert [schedule.next_index(), schedule.next_index(), schedule.next_index()] == [0, 2, None]
    assert schedule.last_index() is None
    schedule.finish(0, 1)
    schedule.finish(2, 0)
    assert schedule.last_index() == 2


def test_schedule_takes_exactly_one_target() -> None:
    with pytest.raises(ValueError):
        Schedule(steps=3, episodes=3)


def test_the_base_seed_constant_matches_the_simulator() -> None:
    from knotlog.recorder.episode import EPISODES_PER_BASE_SEED, episode_seed

    assert dataset.EPISODES_PER_BASE_SEED == EPISODES_PER_BASE_SEED
    assert dataset.base_and_index(episode_seed(7, 42)) == (7, 42)


def test_file_names_round_trip_and_others_are_not_episodes() -> None:
    assert topics.seed_of_file_name(topics.episode_file_name(300_004)) == 300_004
    for name in ("episode-01.mcap", "episode-.mcap", "episode-3.mcap.partial", "x-3.mcap"):
        assert topics.seed_of_file_name(name) is None


def test_prepare_creates_refuses_and_overwrites_only_episode_files(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b"
    dataset.prepare(out, resume=False, overwrite=False)
    assert out.is_dir()
    dataset.prepare(out, resume=False, overwrite=False)  # empty: fine
    for name in ("episode-3.mcap", "episode-4.mcap.partial", "index.duckdb"):
        (out / name).write_bytes(b"x")
    with pytest.raises(KnotlogError, match="is not empty"):
        dataset.prepare(out, resume=False, overwrite=False)
    dataset.prepare(out, resume=True, overwrite=False)
    assert sorted(p.name for p in out.iterdir()) == ["episode-3.mcap", "index.duckdb"]
    dataset.prepare(out, resume=False, overwrite=True)
    assert [p.name for p in out.iterdir()] == ["index.duckdb"]
    (tmp_path / "file").write_text("")
    with pytest.raises(KnotlogError, match="not a folder"):
        dataset.prepare(tmp_path / "file", resume=False, overwrite=False)


def test_remove_beyond_deletes_only_this_base_seeds_later_episodes(tmp_path: Path) -> None:
    for seed in (0, 1, 2, 100_000):
        (tmp_path / topics.episode_file_name(seed)).write_bytes(b"x")
    removed = dataset.remove_beyond(tmp_path, base_seed=0, last_index=0)
    assert sorted(p.name for p in removed) == ["episode-1.mcap", "episode-2.mcap"]
    assert sorted(dataset.episode_files(tmp_path)) == [0, 100_000]


def test_a_knot_that_a_later_step_loses_is_not_counted_as_tied() -> None:
    from knotlog.recorder.progress import StepTally
    from knotlog.recorder.records import StepResult
    from knotlog.schemas.labels import LABEL_FAILURE

    def step(episode: int, n: int, label: str, overhand: bool) -> StepResult:
        return StepResult(episode, n, "tighten", label, "ok", "", "", overhand, 0, 1)

    tally = StepTally()
    for result in (
        step(1, 0, "pass_through", True),
        step(2, 0, "pass_through", True),
        step(1, 1, LABEL_FAILURE, False),  # knot_lost
        step(2, 1, "tighten", True),
    ):
        tally.add(result)
    assert tally.knotted == {2}
    assert "knots tied    1" in tally.summary_lines()
