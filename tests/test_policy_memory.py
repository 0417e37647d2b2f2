"""The robot plans from the camera's cloud and its own memory, nothing else: every logged
plan is rebuilt, byte for byte, from the logged clouds and the logged plans and labels
before it, with no simulator running."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from knotlog_runner import run_knotlog

from knotlog.recorder.log import messages
from knotlog.recorder.memory import EndPlacement, Memory
from knotlog.recorder.policy import draw_variation, perceive, step_rng
from knotlog.recorder.primitives import REGISTRY
from knotlog.recorder.settings import EpisodeSettings
from knotlog.schemas import topics
from knotlog.schemas.episode_file import EpisodeFile, episode_infos, step_results
from knotlog.schemas.generated.knotlog.step_plan_pb2 import StepPlan


@pytest.fixture(scope="module")
def nominal_episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One whole nominal episode (noise 0), as `knotlog record` writes it."""
    out = tmp_path_factory.mktemp("nominal") / "logs"
    done = run_knotlog("record", "--out", str(out), "--episodes", "1", "--noise", "0")
    assert done.returncode == 0, done.stderr
    return out / "episode-0.mcap"


def cloud_of(payload: bytes) -> np.ndarray:
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud

    cloud = PointCloud.FromString(payload)
    assert cloud.point_stride == 12  # float32 x, y, z as the camera gave them
    return np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3)


def replanned(path: Path) -> list[tuple[bytes, bytes, Memory]]:
    """Per step: the logged plan, the plan rebuilt from the log, and the memory carried
    into the step (before its picture was checked against it)."""
    with EpisodeFile.open(path) as episode:
        settings = EpisodeSettings(**json.loads(episode.metadata["episode_settings"]))
        columns = episode.columns([topics.SCENE_POINTS, topics.STEP_PLAN, topics.STEP_RESULT])
        clouds = [cloud_of(p) for p in columns(topics.SCENE_POINTS).in_time_order().payloads()]
        plans = columns(topics.STEP_PLAN).in_time_order().payloads()
        results = step_results(columns)
        seed = int(episode.metadata["seed"])
    assert len(clouds) == len(plans) == len(results) > 0
    memory, out = Memory(), []
    for cloud, logged, result in zip(clouds, plans, results, strict=True):
        carried = memory
        scene, memory = perceive(cloud, memory)
        rng = step_rng(seed, result.index)
        variation = draw_variation(rng, settings.noise)
        plan = REGISTRY[result.attempted].plan(scene, memory, variation, rng)
        rebuilt = messages.step_plan(
            plan,
            variation,
            episode_seed=seed,
            index=result.index,
            primitive=result.attempted,
            time_ns=result.start_time_ns,
        )
        out.append((logged, rebuilt.SerializeToString(deterministic=True), carried))
        memory = memory.after_step(
            result.index,
            result.label != "failure",
            working_end=plan.working_end,
            far_side_xy=plan.far_side_xy,
        )
    return out


def test_every_plan_of_a_nominal_episode_is_rebuilt_from_the_log_alone(
    nominal_episode: Path,
) -> None:
    steps = replanned(nominal_episode)
    for index, (logged, rebuilt, _) in enumerate(steps):
        assert rebuilt == logged, f"step {index}: the plan read something the log does not hold"
    # The memory is not idle: a step after a successful tuck carries where it laid the end.
    plans = [StepPlan.FromString(logged) for logged, _, _ in steps]
    for plan, (_, _, carried) in zip(plans[1:], steps[1:], strict=True):
        before = plans[plan.index - 1]
        if before.primitive == "tuck_under" and before.HasField("working_end"):
            laid = carried.working_end
            tucked = step_label(nominal_episode, plan.index - 1) == "tuck_under"
            assert (laid is not None) == tucked
            if laid is not None:
                assert laid.point_in_world == pytest.approx(
                    (before.working_end.x, before.working_end.y, before.working_end.z)
                )


def test_plans_drawn_with_variation_are_rebuilt_from_the_episode_seed_and_step(
    recorded_one_worker: Path,
) -> None:
    files = sorted(recorded_one_worker.glob("episode-*.mcap"))
    assert files
    for path in files:
        for index, (logged, rebuilt, _) in enumerate(replanned(path)):
            assert rebuilt == logged, f"{path.name} step {index}"
            assert StepPlan.FromString(logged).variation.jitter_m > 0  # default noise


def step_label(path: Path, index: int) -> str:
    with EpisodeFile.open(path) as episode:
        return str(step_results(episode.columns([topics.STEP_RESULT]))[index].label)


def placement(x: float = 0.0, y: float = 0.0) -> EndPlacement:
    return EndPlacement.laid("right", np.array([x, y, 0.006]), np.array([1.0, 0.0]), 0.012)


def test_a_placement_is_remembered_only_after_the_step_that_made_it_succeeded() -> None:
    memory = Memory()
    assert memory.after_step(3, False, working_end=placement()).working_end is None
    kept = memory.after_step(3, True, working_end=placement())
    assert kept.working_end == placement() and kept.left_by_step == 3
    # Any later step moved the rope: what it laid is all that is remembered.
    assert kept.after_step(4, True).working_end is None


def test_a_placement_is_forgotten_when_the_cloud_shows_no_rope_where_it_was_laid() -> None:
    memory = Memory().after_step(0, True, working_end=placement(0.1, 0.2))
    rope_there = np.array([[0.105, 0.2, 0.008], [0.3, 0.3, 0.008]], dtype=np.float32)
    rope_elsewhere = np.array([[0.3, 0.3, 0.008]], dtype=np.float32)
    assert memory.check_against(rope_there).working_end is not None
    assert memory.check_against(rope_elsewhere).working_end is None
    assert memory.check_against(np.zeros((0, 3), dtype=np.float32)).working_end is None


def test_the_standing_end_and_first_length_are_kept_from_picture_to_picture() -> None:
    first = Memory().seen(np.array([0.1, 0.2]), 0.8)
    later = first.seen(np.array([0.12, 0.21]), 0.5)
    assert later.standing_end_xy == (0.12, 0.21) and later.rope_length_m == 0.8


def test_the_far_side_is_forgotten_when_the_cloud_shows_no_rope_along_most_of_it() -> None:
    far = np.column_stack([np.linspace(0.0, 0.1, 11), np.zeros(11)])
    memory = Memory().after_step(2, True, far_side_xy=far)
    assert memory.far_side_xy is not None and len(memory.far_side_xy) == 11
    along = np.column_stack([far + [0.0, 0.004], np.full(11, 0.008)]).astype(np.float32)
    moved = along + np.float32([0.0, 0.05, 0.0])
    assert memory.check_against(along).far_side_xy == memory.far_side_xy
    assert memory.check_against(moved).far_side_xy is None
    assert memory.after_step(3, True).far_side_xy is None  # the next step moved the rope


def test_the_episode_info_says_why_the_episode_ended(nominal_episode: Path) -> None:
    from knotlog.recorder.episode import MAX_STEPS_REASON
    from knotlog.recorder.policy import STOP_REASONS

    with EpisodeFile.open(nominal_episode) as episode:
        columns = episode.columns([topics.STEP_RESULT, topics.EPISODE_INFO])
        info = episode_infos(columns)[-1]
        results = step_results(columns)
    assert info is not None and info.end_reason in (*STOP_REASONS, MAX_STEPS_REASON)
    tied = results[-1].label == "tighten"
    assert (info.end_reason == "knot_tied") == tied, (info.end_reason, results[-1].label)
