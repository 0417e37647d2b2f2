"""One episode file, read into the index's Arrow tables (or why it cannot be).

Only the summary and the small topics are decoded: step results, the episode info,
gripper states and gripper transforms. Scene clouds are only measured (their point
count) unless `clouds` is asked for; the rope and camera topics are not touched. A file
cut short gives the rows of its complete chunks, marked `recovered`.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from analysis.index import decode, rows, tables
from analysis.index.errors import DamagedFileError
from analysis.index.mcapfile import McapFile
from analysis.index.spans import Spans
from recorder.log import topics
from schemas import SCHEMA_VERSION
from schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo
from schemas.generated.knotlog.step_result_pb2 import StepResult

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


def scan(
    data: bytes, identity: FileIdentity, episode_id: int, *, clouds: bool = False
) -> EpisodeRows:
    """The rows of one episode file's content; raises `DamagedFileError` when it has none."""
    file = McapFile.parse(data)
    meta = file.metadata.get(topics.METADATA_NAME)
    by_topic = {channel.topic: channel for channel in file.channels.values()}
    step_channel = by_topic.get(topics.STEP_RESULT.name)
    step_schema = step_channel.schema_name if step_channel is not None else None
    if meta is None or step_schema != StepResult.DESCRIPTOR.full_name:
        if not file.complete and not file.chunks:
            raise DamagedFileError("truncated", "cut short before its first complete chunk")
        described = ", ".join(f"{c.topic} ({c.schema_name or '-'})" for c in by_topic.values())
        raise DamagedFileError(
            "not_knotlog",
            f"MCAP file that is not a knotlog episode (no {topics.METADATA_NAME!r} metadata "
            f"and {topics.STEP_RESULT.name} channel; channels: {described or 'none'})",
        )
    version = meta.get("schema_version", "")
    if version != str(SCHEMA_VERSION):
        raise DamagedFileError(
            "schema_version",
            f"knotlog schema version {version or '?'}, this index reads {SCHEMA_VERSION}",
        )
    if file.statistics is None:
        for ref in file.chunks:
            ref.message_indexes = None  # count every channel's messages by walking
    wanted = {t.name: by_topic[t.name].id for t in _SMALL_TOPICS if t.name in by_topic}
    scene_id = wanted.get(topics.SCENE_POINTS.name, -1)
    transforms_id = wanted.get(topics.GRIPPER_TRANSFORMS.name, -1)
    states_ids = {wanted.get(t.name, -1) for t in topics.GRIPPER_STATES.values()}
    payloads: dict[int, list[bytes]] = defaultdict(list)  # small topics: message by message
    joined: dict[int, list[bytes]] = defaultdict(list)  # large ones: end to end, per chunk
    times: dict[int, list[NDArray[np.int64]]] = defaultdict(list)
    sizes: dict[int, list[NDArray[np.int64]]] = defaultdict(list)  # of the joined payloads
    counts: dict[int, int] = defaultdict(int)
    scene_sizes: list[int] = []
    for ref in file.chunks:
        records = file.read_chunk(ref)
        for channel_id, spans in file.spans(ref, records, set(wanted.values())).items():
            counts[channel_id] += len(spans.times)
            if channel_id not in wanted.values():
                continue
            times[channel_id].append(spans.times)
            if channel_id == transforms_id or channel_id in states_ids:
                joined[channel_id].append(b"".join(spans.payloads(records)))
                sizes[channel_id].append(spans.ends - spans.starts)
            elif channel_id != scene_id or clouds:
                payloads[channel_id].extend(spans.payloads(records))
            if channel_id == scene_id:
                scene_sizes.extend(_cloud_sizes(spans, records))

    def column(topic: topics.Topic) -> rows.Column:
        channel_id = wanted.get(topic.name, -1)
        stamps = np.concatenate(times[channel_id]) if times[channel_id] else np.zeros(0, np.int64)
        lengths = np.concatenate(sizes[channel_id]) if sizes[channel_id] else np.zeros(0, np.int64)
        return rows.Column(stamps, payloads[channel_id], b"".join(joined[channel_id]), lengths)

    try:
        results = sorted(
            (StepResult.FromString(p) for p in column(topics.STEP_RESULT).payloads),
            key=lambda r: r.index,
        )
        infos = [EpisodeInfo.FromString(p) for p in column(topics.EPISODE_INFO).payloads]
        scene = column(topics.SCENE_POINTS)
        steps = rows.steps(results, episode_id, scene.times, scene_sizes)
        cloud_rows = rows.clouds(results, episode_id, scene) if clouds else tables.CLOUDS.empty()
        states = {g: column(t) for g, t in topics.GRIPPER_STATES.items()}
        trajectories = rows.trajectories(
            results, episode_id, column(topics.GRIPPER_TRANSFORMS), states
        )
    except ValueError as e:  # includes protobuf's DecodeError
        raise DamagedFileError("corrupt", f"undecodable message ({e})") from e
    if file.statistics is not None:
        counts = defaultdict(int, file.statistics.channel_message_counts)
        n_messages, start, end = (
            file.statistics.message_count,
            file.statistics.message_start_time,
            file.statistics.message_end_time,
        )
    else:
        seen = [t for chunks in times.values() for t in chunks if len(t)]
        n_messages = sum(counts.values())
        start = int(min(t.min() for t in seen)) if seen else 0
        end = int(max(t.max() for t in seen)) if seen else 0
    knot = infos[-1].overhand if infos else bool(results and results[-1].overhand)
    episode = {
        "episode_id": episode_id,
        "path": identity.path,
        "size_bytes": identity.size_bytes,
        "mtime_ns": identity.mtime_ns,
        "content_hash": identity.content_hash,
        "status": "ok" if file.complete else "recovered",
        "seed": _int(meta.get("seed")),
        "base_seed": _int(meta.get("base_seed")),
        "episode_index": _int(meta.get("index")),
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
    }
    channel_rows = [
        (episode_id, c.topic, c.schema_name, c.schema_encoding, c.message_encoding, counts[c.id])
        for c in sorted(file.channels.values(), key=lambda c: c.id)
    ]
    out = {
        tables.EPISODES.name: pa.Table.from_pylist([episode], schema=tables.EPISODES.schema),
        tables.STEPS.name: steps,
        tables.TRAJECTORIES.name: trajectories,
        tables.CHANNELS.name: rows.from_tuples(tables.CHANNELS, channel_rows),
        tables.CLOUDS.name: cloud_rows,
    }
    return EpisodeRows(str(episode["status"]), out)


def _cloud_sizes(spans: Spans, records: bytes) -> list[int]:
    view = memoryview(records)  # slices of a view copy nothing
    return [
        decode.cloud_size(view[a:b])
        for a, b in zip(spans.starts.tolist(), spans.ends.tolist(), strict=True)
    ]


def _int(text: str | None) -> int | None:
    return int(text) if text is not None and text.lstrip("-").isdigit() else None
