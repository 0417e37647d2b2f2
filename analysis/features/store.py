"""Features in the index: the `features` table, loading each indexed step as a
`StepSample` (trajectories from the index, the scene cloud from the index's `clouds`
table when it holds the episode's, else from the episode's MCAP file), and computing
what is missing.

A row is one step's vector of one kind, keyed by (episode_id, step, kind) and stamped
with the parameter hash (`knotlog.analysis.feature_kinds.params_hash`: sha256 of the kind
and the transformer's `get_params()` as JSON) and the episode file's content hash: a row
is recomputed only when either changed.
Every step is computed on its own, so vectors do not depend on the number of workers.
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from knotlog.analysis.features.base import StepFeatures
from knotlog.analysis.features.samples import StepSample, Trajectory
from knotlog.analysis.features.vectors import (
    DENSE_VECTOR_MACRO,
    FEATURES_DDL,
    FEATURES_SCHEMA,
    OLD_LAYOUT_UPGRADE,
    vector_columns,
)
from knotlog.analysis.index import database, keys
from knotlog.core.errors import KnotlogError

GRIPPERS = ("left", "right")
SCENE_TOPIC = "/camera/points"

# -- the database -------------------------------------------------------------------------


def open_index(db_path: Path) -> duckdb.DuckDBPyConnection:
    """The index, opened for writing the features table; one-line errors otherwise."""
    database.require_index(db_path)
    con = database.connect(db_path)
    names = {row[0] for row in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
    missing = {"episodes", "steps", "trajectories"} - names
    if missing:
        con.close()
        raise KnotlogError(
            f"{db_path} is not a knotlog index (no {', '.join(sorted(missing))} table); "
            "make one with `knotlog index`"
        )
    try:
        columns = {
            row[0]
            for row in con.execute(
                "SELECT column_name FROM duckdb_columns() WHERE table_name = 'features'"
            ).fetchall()
        }
        with database.transaction(con):
            if "vector" in columns:
                for statement in OLD_LAYOUT_UPGRADE:
                    con.execute(statement)
            con.execute(FEATURES_DDL)
            con.execute(DENSE_VECTOR_MACRO)
    except duckdb.Error as e:  # a full disk
        con.close()
        raise database.write_failed(db_path, e) from e
    return con


@dataclass
class EpisodeTask:
    """What a worker needs to compute one episode's missing features."""

    episode_id: int
    path: Path  # the MCAP file, absolute
    content_hash: str
    camera_position: NDArray[np.float64]
    steps: list[tuple[int, int, int]]  # (step, start_ns, end_ns), only steps to compute
    kinds: dict[int, list[str]]  # step -> kinds to compute
    trajectories: dict[int, dict[str, Trajectory]] = field(default_factory=dict)
    clouds: dict[int, NDArray[np.float32]] | None = None  # from the index, or read the file
    # The steps a cloud message is matched against, when not `steps`: those of the whole
    # episode's task when this one is a batch of it (the same clouds either way).
    cloud_windows: list[tuple[int, int, int]] | None = None


def _camera_position(pose_json: str | None) -> NDArray[np.float64]:
    if not pose_json:
        return np.zeros(3)
    pose = json.loads(pose_json)
    return np.asarray(pose.get("position", (0.0, 0.0, 0.0)), dtype=np.float64).reshape(3)


def plan(
    con: duckdb.DuckDBPyConnection, db_path: Path, hashes: Mapping[str, str]
) -> tuple[list[EpisodeTask], int]:
    """The episodes with steps whose features of some kind are missing or stale, and the
    number of indexed steps. Removes rows of steps no longer indexed."""
    (n_steps,) = con.execute("SELECT count(*) FROM steps").fetchone() or (0,)
    if not n_steps:
        raise KnotlogError(f"the index {db_path} holds no steps; index episode files first")
    con.execute(
        "DELETE FROM features WHERE (episode_id, step) NOT IN (SELECT episode_id, step FROM steps)"
    )
    wanted = pa.table(
        {"kind": pa.array(list(hashes)), "params_hash": pa.array(list(hashes.values()))}
    )
    con.register("wanted_kinds", wanted)
    todo = con.execute(
        """
        SELECT s.episode_id, s.step, s.start_ns, s.end_ns, w.kind,
               e.path, e.content_hash, e.camera_pose, e.clouds
        FROM steps s JOIN episodes e USING (episode_id) CROSS JOIN wanted_kinds w
        WHERE NOT EXISTS (
            SELECT 1 FROM features f
            WHERE f.episode_id = s.episode_id AND f.step = s.step AND f.kind = w.kind
              AND f.params_hash = w.params_hash AND f.content_hash = e.content_hash)
        ORDER BY s.episode_id, s.step, w.kind
        """
    ).fetchall()
    con.unregister("wanted_kinds")
    db_dir = db_path.resolve().parent
    tasks: dict[int, EpisodeTask] = {}
    for episode_id, step, start, end, kind, path, content, pose, clouds in todo:
        task = tasks.get(episode_id)
        if task is None:
            task = tasks[episode_id] = EpisodeTask(
                episode_id, keys.file_path(path, db_dir), content, _camera_position(pose), [], {}
            )
            task.clouds = {} if clouds else None
        if step not in task.kinds:
            task.steps.append((step, start, end))
            task.kinds[step] = []
        task.kinds[step].append(kind)
    for task in tasks.values():
        _load_trajectories(con, task)
        if task.clouds is not None:
            _load_clouds(con, task)
        elif not task.path.is_file():
            raise KnotlogError(
                f"{task.path}: episode file is gone (indexed as episode {task.episode_id}); "
                "run `knotlog index` again"
            )
    return [tasks[k] for k in sorted(tasks)], int(n_steps)


def _arrow(con: duckdb.DuckDBPyConnection, sql: str, params: list[Any]) -> pa.Table:
    table: pa.Table = con.sql(sql, params=params).to_arrow_table()
    return table


def _load_trajectories(con: duckdb.DuckDBPyConnection, task: EpisodeTask) -> None:
    steps = [s for s, _, _ in task.steps]
    table = _arrow(
        con,
        "SELECT step, gripper, time_ns, x, y, z, qx, qy, qz, qw, coalesce(closed, false) AS c "
        "FROM trajectories WHERE episode_id = ? AND list_contains(?, step) "
        "ORDER BY step, gripper, time_ns",
        [task.episode_id, steps],
    )
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    keys = list(zip(cols["step"].tolist(), cols["gripper"].tolist(), strict=True))
    bounds: dict[tuple[int, str], list[int]] = {}
    for i, key in enumerate(keys):
        bounds.setdefault(key, [i, i])[1] = i + 1
    for (step, gripper), (a, b) in bounds.items():
        task.trajectories.setdefault(step, {})[gripper] = Trajectory.from_arrays(
            cols["time_ns"][a:b],
            np.stack([cols[k][a:b] for k in "xyz"], axis=1),
            np.stack([cols[k][a:b] for k in ("qx", "qy", "qz", "qw")], axis=1),
            cols["c"][a:b],
        )


def _load_clouds(con: duckdb.DuckDBPyConnection, task: EpisodeTask) -> None:
    steps = [s for s, _, _ in task.steps]
    table = _arrow(
        con,
        "SELECT step, points FROM clouds WHERE episode_id = ? AND list_contains(?, step)",
        [task.episode_id, steps],
    )
    points = table.column("points").combine_chunks()
    offsets = points.offsets.to_numpy()
    flat = points.values.flatten().to_numpy().reshape(-1, 3)
    clouds: dict[int, NDArray[np.float32]] = {}
    for i, step in enumerate(table.column("step").to_pylist()):
        clouds[step] = np.ascontiguousarray(flat[offsets[i] : offsets[i + 1]], np.float32)
    task.clouds = clouds


def write(con: duckdb.DuckDBPyConnection, rows: pa.Table) -> None:
    """Replace the (episode_id, step, kind) rows of `rows` with them, in one transaction."""
    if not rows.num_rows:
        return
    database.replace_rows(
        con,
        "features",
        rows,
        delete_where="(episode_id, step, kind) IN "
        f"(SELECT episode_id, step, kind FROM {database.INCOMING})",
    )


# -- computing ----------------------------------------------------------------------------


def read_clouds(task: EpisodeTask, data: bytes | None = None) -> dict[int, NDArray[np.float32]]:
    """Each step's scene cloud (the first one logged in it) from the episode's MCAP file,
    or from `data`, that file's content read elsewhere."""
    from knotlog.schemas.clouds import cloud_points
    from knotlog.schemas.episode_file import EpisodeFile

    windows = task.steps if task.cloud_windows is None else task.cloud_windows
    starts = np.array([s for _, s, _ in windows], np.int64)
    ends = np.array([e for _, _, e in windows], np.int64)
    order = np.argsort(starts)
    out: dict[int, NDArray[np.float32]] = {}
    episode = (  # as before: no recovered file
        EpisodeFile.open(task.path, finished=True)
        if data is None
        else EpisodeFile.named(data, task.path, finished=True)
    )
    with episode:
        scene = episode.columns([SCENE_TOPIC])(SCENE_TOPIC).in_time_order()
        for time_ns, payload in zip(scene.times.tolist(), scene.payloads(), strict=True):
            k = int(np.searchsorted(starts[order], time_ns, side="right")) - 1
            if k < 0:
                continue
            i = int(order[k])
            step = windows[i][0]
            if time_ns <= ends[i] and step in task.kinds and step not in out:
                out[step] = cloud_points(payload)
    return out


@dataclass(frozen=True)
class EpisodeResult:
    episode_id: int
    content_hash: str
    rows: list[tuple[int, str, NDArray[np.float64]]]  # (step, kind, vector)


def step_sample(
    task: EpisodeTask, step: int, clouds: Mapping[int, NDArray[np.float32]]
) -> StepSample:
    """One step of `task` as the transformers see it (an empty cloud when none was logged)."""
    points = clouds.get(step)
    return StepSample(
        np.asarray(points, np.float32).reshape(-1, 3)
        if points is not None
        else np.zeros((0, 3), np.float32),
        task.camera_position,
        task.trajectories.get(step, {}),
        task.episode_id,
        step,
    )


def compute(
    task: EpisodeTask, estimators: Mapping[str, StepFeatures], data: bytes | None = None
) -> EpisodeResult:
    """`task`'s rows; its clouds from the index, else from `data` (the episode file's
    content) when given, else from its file."""
    clouds = task.clouds if task.clouds is not None else read_clouds(task, data)
    rows = []
    for step, _, _ in task.steps:
        sample = step_sample(task, step, clouds)
        for kind in task.kinds[step]:
            rows.append((step, kind, estimators[kind].transform([sample])[0]))
    return EpisodeResult(task.episode_id, task.content_hash, rows)


_WORKER_ESTIMATORS: dict[str, StepFeatures] = {}


def _init_worker(estimators: dict[str, StepFeatures]) -> None:
    _WORKER_ESTIMATORS.update(estimators)


def _compute_in_worker(task: EpisodeTask) -> EpisodeResult:
    return compute(task, _WORKER_ESTIMATORS)


def compute_all(
    tasks: Sequence[EpisodeTask], estimators: dict[str, StepFeatures], workers: int
) -> Iterator[EpisodeResult]:
    """Results in task order, by `workers` processes (in this one when 1)."""
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            yield compute(task, estimators)
        return
    for module in ("knotlog.schemas.clouds", "knotlog.schemas.episode_file"):
        importlib.import_module(module)  # once, before the workers fork

    count = min(workers, len(tasks), os.cpu_count() or 1)
    with ProcessPoolExecutor(count, initializer=_init_worker, initargs=(estimators,)) as pool:
        yield from pool.map(_compute_in_worker, tasks)


def result_rows(
    results: Sequence[EpisodeResult], params: Mapping[str, tuple[str, str]]
) -> pa.Table:
    """Arrow rows of results; `params[kind]` is (hash, JSON)."""
    flat = [(r.episode_id, r.content_hash, *row) for r in results for row in r.rows]
    vectors = [np.asarray(v, np.float64) for *_, v in flat]
    indices, values = vector_columns(vectors)
    return pa.Table.from_arrays(
        [
            pa.array([f[0] for f in flat], pa.int64()),
            pa.array([f[2] for f in flat], pa.int32()),
            pa.array([f[3] for f in flat], pa.string()),
            pa.array([params[f[3]][0] for f in flat], pa.string()),
            pa.array([params[f[3]][1] for f in flat], pa.string()),
            pa.array([f[1] for f in flat], pa.string()),
            pa.array([len(v) for v in vectors], pa.int32()),
            indices,
            values,
        ],
        schema=FEATURES_SCHEMA,
    )
