"""`knotlog index`: the tables hold what was recorded, row for row."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from index_support import copy_episodes, recorded, rows
from knotlog_runner import knotlog
from policy_support import record_misaimed_episode

from knotlog.schemas import clouds as point_clouds


@pytest.fixture(scope="module")
def indexed(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    logs = tmp_path_factory.mktemp("tables") / "logs"
    copy_episodes(recorded_one_worker, logs)
    # A failure step on purpose: the ready views must count one (the small recording
    # may hold none: whether its episodes fail depends on the machine's arithmetic).
    record_misaimed_episode(logs, index=7)
    return logs


def test_rows_match_the_recording(indexed: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = knotlog(capsys, "index", str(indexed))
    assert run.code == 0, run.err
    db = indexed / "index.duckdb"
    files = sorted(indexed.glob("*.mcap"))
    assert f"indexed    {len(files)}" in run.out and run.err == ""
    assert rows(db, "SELECT count(*) FROM episodes") == [(len(files),)]
    for path in files:
        want = recorded(path)
        (episode_id, seed, status, n_steps), *_ = rows(
            db,
            f"SELECT episode_id, seed, status, n_steps FROM episodes WHERE path = '{path.name}'",
        )
        assert (seed, status, n_steps) == (want.seed, "ok", len(want.steps))
        got_steps = rows(
            db,
            "SELECT step, attempted, label, reason, crossings_before, crossings_after, "
            f"start_ns, end_ns, n_scene_points FROM steps WHERE episode_id = {episode_id} "
            "ORDER BY step",
        )
        assert got_steps == [
            (
                s.index,
                s.attempted,
                s.label,
                s.reason,
                s.crossings_before,
                s.crossings_after,
                s.start_time_ns,
                s.end_time_ns,
                len(cloud),
            )
            for s, cloud in zip(want.steps, want.clouds, strict=True)
        ]
        ((samples,),) = rows(
            db, f"SELECT count(*) FROM trajectories WHERE episode_id = {episode_id}"
        )
        assert samples == want.transforms
        (first,) = rows(
            db,
            f"SELECT x, y, z FROM trajectories WHERE episode_id = {episode_id} "
            "AND gripper = 'left' ORDER BY time_ns LIMIT 1",
        )
        assert first == pytest.approx(want.first_pose)
        channels = rows(
            db, f"SELECT topic, message_count FROM channels WHERE episode_id = {episode_id}"
        )
        assert dict(channels) == want.channels
    assert rows(db, "SELECT count(*) FROM clouds") == [(0,)]
    assert rows(db, "SELECT count(*) FROM trajectories WHERE closed IS NULL") == [(0,)]


def test_clouds_only_with_the_option_and_read_back_exactly(
    indexed: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    db = tmp_path / "clouds.duckdb"

    def refuse(payload: bytes) -> np.ndarray:
        raise AssertionError("a cloud payload was decoded without --clouds")

    with monkeypatch.context() as patch:
        patch.setattr(point_clouds, "cloud_points", refuse)
        assert knotlog(capsys, "index", str(indexed), "--db", str(db)).code == 0
    run = knotlog(capsys, "index", str(indexed), "--db", str(db), "--clouds")
    assert run.code == 0 and f"indexed    {len(list(indexed.glob('*.mcap')))}" in run.out
    for path in sorted(indexed.glob("*.mcap")):
        want = recorded(path)
        got = rows(
            db,
            "SELECT c.points FROM clouds c JOIN episodes e USING (episode_id) "
            f"WHERE ends_with(e.path, '/{path.name}') "
            "ORDER BY c.step",
        )
        assert len(got) == len(want.clouds)
        for (points,), cloud in zip(got, want.clouds, strict=True):
            assert np.array_equal(np.array(points, np.float32), cloud)


def test_ready_views(indexed: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert knotlog(capsys, "index", str(indexed)).code == 0
    db = indexed / "index.duckdb"
    ((steps,),) = rows(db, "SELECT count(*) FROM steps")
    assert sum(int(n) for _, n, _ in rows(db, "FROM label_counts")) == steps
    outcomes = rows(db, "SELECT n_steps, successes + failures, labels FROM episode_outcomes")
    assert len(outcomes) == len(list(indexed.glob("*.mcap")))
    assert all(n == total == len(labels) for n, total, labels in outcomes)
    failures = rows(db, "SELECT sum(failures) FROM failure_reasons")
    assert failures == rows(db, "SELECT count(*) FROM steps WHERE label = 'failure'")
    assert rows(db, "SELECT reason FROM failure_reasons WHERE reason = 'missed_grasp'")
