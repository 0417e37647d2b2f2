"""Helpers of the index tests: copies of the session's recording, and what the recorded
files hold, read with nothing but the mcap library and the message classes (not with the
indexer's code)."""

from __future__ import annotations

import io
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from mcap.reader import make_reader
from mcap.writer import Writer

from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult


def copy_episodes(source: Path, target: Path, count: int | None = None) -> list[Path]:
    """The recording's episode files copied into `target` (`count` of them, cycling
    through the originals under new names when more are asked for)."""
    originals = sorted(source.glob("episode-*.mcap"))
    target.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(len(originals) if count is None else count):
        path = target / (originals[i].name if count is None else f"episode-{i}.mcap")
        shutil.copyfile(originals[i % len(originals)], path)
        out.append(path)
    return out


def not_knotlog_mcap() -> bytes:
    """A valid MCAP file that is not a knotlog episode: one JSON message on /chatter."""
    out = io.BytesIO()
    writer = Writer(out)
    writer.start()
    schema = writer.register_schema("demo", "jsonschema", b"{}")
    channel = writer.register_channel("/chatter", "json", schema)
    writer.add_message(channel, log_time=1, data=b"{}", publish_time=1)
    writer.finish()  # type: ignore[no-untyped-call]
    return out.getvalue()


def rewritten(
    data: bytes,
    *,
    metadata: dict[str, str] | None = None,
    dropped: tuple[str, ...] = (),
    **options: Any,
) -> bytes:
    """An MCAP file's messages and metadata written again by the mcap library's `Writer`
    (with these `Writer` options: compression, indexes, ...), its `episode` metadata
    updated with `metadata`, without the messages of the `dropped` topics."""
    reader = make_reader(io.BytesIO(data))
    records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    messages = [
        (schema, channel, message)
        for schema, channel, message in make_reader(io.BytesIO(data)).iter_messages(
            log_time_order=False
        )
        if channel.topic not in dropped
    ]
    records["episode"].update(metadata or {})
    out = io.BytesIO()
    writer = Writer(out, **options)
    writer.start(profile="", library="test")
    channels: dict[int, int] = {}
    for schema, channel, message in messages:
        if channel.id not in channels:
            assert schema is not None
            schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
            channels[channel.id] = writer.register_channel(
                channel.topic, channel.message_encoding, schema_id, channel.metadata
            )
        writer.add_message(
            channels[channel.id], message.log_time, message.data, message.publish_time
        )
    for name, values in records.items():
        writer.add_metadata(name, values)
    writer.finish()  # type: ignore[no-untyped-call]
    return out.getvalue()


@dataclass
class Recorded:
    seed: int
    steps: list[StepResult]
    transforms: int  # gripper pose samples
    first_pose: tuple[float, float, float]
    channels: dict[str, int]  # topic -> messages
    clouds: list[np.ndarray]


def recorded(path: Path) -> Recorded:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = summary.statistics.channel_message_counts
        channels = {c.topic: counts.get(i, 0) for i, c in summary.channels.items()}
        meta = next(m for m in reader.iter_metadata() if m.name == "episode")
        steps, transforms, first, clouds = [], 0, None, []
        for _, channel, message in reader.iter_messages():
            if channel.topic == "/step/result":
                steps.append(StepResult.FromString(message.data))
            elif channel.topic == "/tf/grippers":
                tfs = FrameTransforms.FromString(message.data).transforms
                transforms += len(tfs)
                if first is None:
                    t = tfs[0].translation
                    first = (t.x, t.y, t.z)
            elif channel.topic == "/camera/points":
                cloud = PointCloud.FromString(message.data)
                clouds.append(np.frombuffer(cloud.data, "<f4").reshape(-1, 3))
    assert first is not None
    return Recorded(int(meta.metadata["seed"]), steps, transforms, first, channels, clouds)


def rows(db: Path, sql: str) -> list[tuple[Any, ...]]:
    con = duckdb.connect(str(db), read_only=True)
    try:
        return con.execute(sql).fetchall()
    finally:
        con.close()


def arrow_rows(db: Path, sql: str) -> pa.Table:
    """`rows`, as an Arrow table (lists of doubles as one buffer of values)."""
    con = duckdb.connect(str(db), read_only=True)
    try:
        table: pa.Table = con.sql(sql).to_arrow_table()
        return table
    finally:
        con.close()


def snapshot(db: Path) -> dict[str, list[tuple[Any, ...]]]:
    """Every table's rows, sorted."""
    names = (
        "episodes",
        "steps",
        "trajectories",
        "channels",
        "clouds",
        "index_errors",
        "index_info",
    )
    return {name: sorted(rows(db, f"SELECT * FROM {name}"), key=repr) for name in names}
