"""One episode file, read into the index's Arrow tables (or why it cannot be).

Only the summary and the small topics are decoded: step results, the episode info,
gripper states and gripper transforms. Scene clouds are only measured (their point
count) unless `clouds` is asked for; the rope and camera topics are not touched. A file
cut short gives the rows of its complete chunks, marked `recovered`.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass

import pyarrow as pa
from google.protobuf.message import DecodeError

from knotlog.analysis.index import rows
from knotlog.schemas import SCHEMA_VERSION, topics
from knotlog.schemas.clouds import cloud_size
from knotlog.schemas.episode_file import EpisodeFile, episode_infos, step_results, undecodable
from knotlog.schemas.mcapio.damage import DamagedFileError
from knotlog.schemas.mcapio.file import Data

_SMALL_TOPICS = (
    topics.STEP_RESULT,
    topics.EPISODE_INFO,
    topics.SCENE_POINTS,
    topics.GRIPPER_TRANSFORMS,
    *topics.GRIPPER_STATES.values(),
)


@dataclass(frozen=True)
class FileIdentity:
    path: str  # as stored in the index: relative to the database's folder
    size_bytes: int
    mtime_ns: int
    content_hash: str


@dataclass(frozen=True)
class EpisodeRows:
    status: str  # "ok" or "recovered"
    rows: dict[str, pa.Table]  # table name -> this file's rows
    recorded_steps: int | None = None  # the episode info's step count; None without one


def scan(
    data: Data, identity: FileIdentity, episode_id: int, *, clouds: bool = False
) -> EpisodeRows:
    """The rows of one episode file's content; raises `DamagedFileError` when it has none."""
    parts = scan_parts(data, identity, episode_id, clouds=clouds)
    return EpisodeRows(parts.status, rows.tables_of([parts]), parts.recorded_steps)


def scan_parts(
    data: Data, identity: FileIdentity, episode_id: int, *, clouds: bool = False
) -> rows.EpisodeParts:
    """`scan`'s rows before they are Arrow tables (the indexer makes those per batch);
    they hold nothing of `data`, which may be a buffer reused for the next file."""
    with EpisodeFile(data) as episode:
        return _parts(episode, identity, episode_id, clouds=clouds)


def _parts(
    episode: EpisodeFile, identity: FileIdentity, episode_id: int, *, clouds: bool
) -> rows.EpisodeParts:
    meta = episode.metadata
    column = episode.columns(_SMALL_TOPICS)
    try:
        results = step_results(column)
        for r in results:  # what goes into INTEGER and BIGINT columns must fit them
            _in_range("a step result's index", r.index, bits=32)
            _in_range("a step result's start_time_ns", r.start_time_ns, bits=64)
            _in_range("a step result's end_time_ns", r.end_time_ns, bits=64)
            _in_range("a step result's guard.chosen", r.guard.chosen, bits=32)
        infos = episode_infos(column)
        scene = column(topics.SCENE_POINTS)
        scene_sizes = [cloud_size(p) for p in scene.views()]
        steps = rows.steps(results, episode_id, scene.times, scene_sizes)
        cloud_rows = rows.clouds(results, episode_id, scene) if clouds else None
        states = {g: column(t) for g, t in topics.GRIPPER_STATES.items()}
        trajectory = rows.trajectories(results, column(topics.GRIPPER_TRANSFORMS), states)
    except (ValueError, DecodeError) as e:
        raise undecodable(e) from e
    statistics = episode.statistics(column)
    counts = defaultdict(int, statistics.counts)
    if episode.summarised:
        _in_range("a channel's message count", max(counts.values(), default=0), bits=64)
        _in_range("the message count", statistics.messages, bits=64)
        _in_range("the message start time", statistics.start_ns, bits=64)
        _in_range("the message end time", statistics.end_ns, bits=64)
    n_messages, start, end = statistics.messages, statistics.start_ns, statistics.end_ns
    knot = infos[-1].overhand if infos else bool(results and results[-1].overhand)
    row = {
        "episode_id": episode_id,
        "path": identity.path,
        "size_bytes": identity.size_bytes,
        "mtime_ns": identity.mtime_ns,
        "content_hash": identity.content_hash,
        "status": "ok" if episode.complete else "recovered",
        "seed": _int(meta, "seed", bits=64),
        "base_seed": _int(meta, "base_seed", bits=64),
        "episode_index": _int(meta, "index", bits=32),
        "software_version": meta.get("software_version"),
        "schema_version": SCHEMA_VERSION,
        "simulator": meta.get("simulator"),
        "images": meta.get("images") == "true",
        "n_steps": len(results),
        "n_messages": n_messages,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9,
        "knot_tied": knot,
        "clouds": clouds,
        "episode_settings": meta.get("episode_settings"),
        "camera_intrinsics": meta.get("camera_intrinsics"),
        "camera_pose": meta.get("camera_pose"),
        **_guard(meta.get("guard")),
    }
    channel_rows = [
        (episode_id, c.topic, c.schema_name, c.schema_encoding, c.message_encoding, counts[c.id])
        for c in episode.channels
    ]
    status = str(row["status"])
    return rows.EpisodeParts(
        status,
        episode_id,
        row,
        steps,
        trajectory,
        channel_rows,
        cloud_rows,
        recorded_steps=infos[-1].steps if infos else None,
    )


def _guard(text: str | None) -> dict[str, object]:
    """The episodes row's guard columns, from the `guard` metadata key's JSON: NULL each
    where it is absent or not what it should be (the key only describes the recording, so
    an odd one does not make the file damaged)."""
    try:
        guard = json.loads(text) if text is not None else {}
    except (ValueError, RecursionError):  # not JSON, or nested too deep to parse
        guard = {}
    get = guard.get if isinstance(guard, dict) else {}.get
    return {
        "guard_model_sha256": _text(get("model_sha256")),
        "guard_kind": _text(get("model_kind")),
        "guard_candidates": _json_int(get("candidates"), bits=32),
        "guard_threshold": _json_float(get("threshold")),
    }


def _text(value: object) -> str | None:
    return value if isinstance(value, str) else None


def _json_int(value: object, *, bits: int) -> int | None:
    if isinstance(value, bool) or not isinstance(value, int):
        return None
    return value if -(2 ** (bits - 1)) <= value < 2 ** (bits - 1) else None


def _json_float(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        return float(value)
    except OverflowError:  # an integer beyond any double
        return None


def _int(meta: Mapping[str, str], key: str, *, bits: int) -> int | None:
    """A whole number of the `episode` metadata, None when absent or not a number."""
    text = meta.get(key)
    if text is None or not text.lstrip("-").isdigit():
        return None
    return _in_range(f"episode metadata {key}", int(text), bits=bits)


def _in_range(what: str, value: int, *, bits: int) -> int:
    """`value`, for a column of `bits`-bit signed integers: one too large for it makes the
    file damaged (rather than failing the batch of files it is written in)."""
    if not -(2 ** (bits - 1)) <= value < 2 ** (bits - 1):
        raise DamagedFileError("corrupt", f"{what} = {value} is out of range")
    return value
