"""Writes one episode to `<out>/episode-<seed>.mcap`, crash-safely.

The file is written as `episode-<seed>.mcap.partial`: zstd chunks with CRCs, closed
(flushed to the OS) after every step, so a killed recording loses at most the step in
progress, and the complete chunks of a `.partial` stay readable. `finish` writes the
summary and indexes, fsyncs, and renames the file to its final name atomically, so a
file under its final name is always complete. A file recorded elsewhere (a Ray task's)
arrives whole and is written the same way (`write_finished`).
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING

from google.protobuf.message import Message
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from knotlog import __version__
from knotlog.core.output_files import cannot_write, publish
from knotlog.recorder.log import messages
from knotlog.recorder.log.header import EpisodeHeader, compact_json
from knotlog.schemas import topics
from knotlog.schemas.descriptors import file_descriptor_set
from knotlog.schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo

if TYPE_CHECKING:
    from knotlog.recorder.records import StepRecord

DEFAULT_CHUNK_SIZE = 4 * 1024 * 1024  # a step is usually one chunk; images split it


def partial_path(path: Path) -> Path:
    return path.with_name(path.name + topics.PARTIAL_SUFFIX)


def write_finished(path: Path, data: bytes, *, fsync: bool = True) -> None:
    """A finished episode file received whole (from a Ray task) written where it belongs
    as `EpisodeWriter` writes one: into its `.partial`, then `publish`ed.

    Raises
    ------
    KnotlogError
        The file cannot be written (its `.partial` may stay: `--resume` discards it).
    """
    partial = partial_path(path)
    try:
        with open(partial, "wb") as file:
            file.write(data)
        publish(partial, path, fsync=fsync)
    except OSError as e:
        raise cannot_write(path, e) from e


class EpisodeWriter:
    """A context manager: `with EpisodeWriter(path, header=h) as w: w.write_step(r)`.

    Leaving the block normally finishes the file; leaving it by an exception closes the
    `.partial` and leaves it (what a crash would leave)."""

    def __init__(
        self,
        path: Path,
        *,
        header: EpisodeHeader,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        fsync: bool = True,
    ) -> None:
        self.path, self.header = Path(path), header
        self.partial = partial_path(self.path)
        self._chunk_size, self._fsync = chunk_size, fsync
        self._file: IO[bytes] | None = None
        self._mcap: Writer | None = None
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._labels: list[str] = []
        self._overhand = False
        self._end_time_ns = 0
        self.bytes_written = 0
        self.end_reason = ""  # why the episode ended, for the episode info (set before finish)

    # -- lifecycle ------------------------------------------------------------------

    def __enter__(self) -> EpisodeWriter:
        self._file = open(self.partial, "wb")  # closed by finish or abort
        mcap = Writer(
            self._file,
            chunk_size=self._chunk_size,
            compression=CompressionType.ZSTD,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        mcap.start(profile=topics.PROFILE, library=f"knotlog/{__version__}; {LIBRARY_IDENTIFIER}")
        schema_ids: dict[str, int] = {}
        for topic in topics.topics(images=self.header.images):
            if topic.schema not in schema_ids:
                data = file_descriptor_set(messages.descriptor(topic))
                schema_ids[topic.schema] = mcap.register_schema(
                    topic.schema, topics.SCHEMA_ENCODING, data
                )
            self._channels[topic.name] = mcap.register_channel(
                topic.name, topics.MESSAGE_ENCODING, schema_ids[topic.schema]
            )
        mcap.add_metadata(topics.METADATA_NAME, self.header.metadata())
        self._mcap = mcap
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.finish()
        else:
            self.abort()

    def finish(self) -> Path:
        """Write the episode info, summary and indexes; fsync; rename to the final name."""
        mcap, file = self._open()
        self._write(topics.EPISODE_INFO, self._episode_info(), self._end_time_ns)
        mcap.finish()  # type: ignore[no-untyped-call]
        file.flush()
        self.bytes_written = file.tell()
        file.close()
        self._mcap = self._file = None
        publish(self.partial, self.path, fsync=self._fsync)
        return self.path

    def abort(self) -> None:
        """Close the `.partial` as it stands (its flushed steps stay readable)."""
        if self._file is not None:
            self._file.close()
        self._mcap = self._file = None

    # -- writing --------------------------------------------------------------------

    def write_step(self, record: StepRecord) -> None:
        """Write a finished step's messages in log-time order, then close the chunk."""
        mcap, _ = self._open()
        for topic, message, time_ns in _step_messages(record, self.header):
            self._write(topic, message, time_ns)
        mcap.flush()  # type: ignore[no-untyped-call]  # closes the chunk and flushes the file to the OS
        result = record.result
        self._labels.append(result.label)
        self._overhand = result.overhand
        self._end_time_ns = result.end_time_ns

    def _write(self, topic: topics.Topic, message: Message, time_ns: int) -> None:
        mcap, _ = self._open()
        channel = self._channels[topic.name]
        sequence = self._sequence.get(channel, 0)
        self._sequence[channel] = sequence + 1
        mcap.add_message(
            channel,
            log_time=time_ns,
            data=message.SerializeToString(deterministic=True),
            publish_time=time_ns,
            sequence=sequence,
        )

    def _open(self) -> tuple[Writer, IO[bytes]]:
        if self._mcap is None or self._file is None:
            raise RuntimeError(f"{self.partial} is not open for writing")
        return self._mcap, self._file

    def _episode_info(self) -> EpisodeInfo:
        h, meta = self.header, self.header.metadata()
        return EpisodeInfo(
            seed=h.seed,
            base_seed=h.base_seed,
            index=h.index,
            software_version=h.software_version,
            schema_version=h.schema_version,
            episode_settings_json=meta["episode_settings"],
            rope_params_json=meta["rope_params"],
            gripper_params_json=meta["gripper_params"],
            physics_params_json=meta["physics_params"],
            camera_json=compact_json(
                {k: json.loads(meta[k]) for k in ("camera_intrinsics", "camera_pose")}
            ),
            images=h.images,
            steps=len(self._labels),
            labels=self._labels,
            overhand=self._overhand,
            end_time_ns=self._end_time_ns,
            end_reason=self.end_reason,
            guard_json=meta.get("guard", ""),
        )


def _step_messages(
    record: StepRecord, header: EpisodeHeader
) -> Iterator[tuple[topics.Topic, Message, int]]:
    """(topic, message, log time) of one step, in non-decreasing log time."""
    start = record.result.start_time_ns
    camera = header.camera
    yield topics.CAMERA_TRANSFORM, messages.camera_transform(camera, time_ns=start), start
    yield topics.CAMERA_CALIBRATION, messages.camera_calibration(camera, time_ns=start), start
    cloud = messages.point_cloud(
        record.scene_points_in_world, time_ns=start, frame_id=topics.WORLD_FRAME
    )
    yield topics.SCENE_POINTS, cloud, start
    if record.plan is not None and record.variation is not None:
        result = record.result
        plan = messages.step_plan(
            record.plan,
            record.variation,
            episode_seed=result.episode,
            index=result.step,
            primitive=result.attempted,
            time_ns=start,
        )
        yield topics.STEP_PLAN, plan, start
    if header.images and record.rgb is not None and record.depth_m is not None:
        yield topics.CAMERA_COLOR, messages.color_image(record.rgb, time_ns=start), start
        yield topics.CAMERA_DEPTH, messages.depth_image(record.depth_m, time_ns=start), start
    yield from heapq.merge(
        _gripper_messages(record), _rope_messages(record), key=lambda item: item[2]
    )
    end = record.result.end_time_ns
    yield topics.STEP_RESULT, messages.step_result(record.result), end


def _gripper_messages(record: StepRecord) -> Iterator[tuple[topics.Topic, Message, int]]:
    samples = record.gripper_samples
    i = 0
    while i < len(samples):  # samples come in groups, one per gripper, at the same time
        j = i
        while j < len(samples) and samples[j].log_time_ns == samples[i].log_time_ns:
            j += 1
        group, time_ns = samples[i:j], samples[i].log_time_ns
        yield topics.GRIPPER_TRANSFORMS, messages.gripper_transforms(group), time_ns
        for sample in group:
            yield topics.GRIPPER_STATES[sample.gripper], messages.gripper_state(sample), time_ns
        i = j


def _rope_messages(record: StepRecord) -> Iterator[tuple[topics.Topic, Message, int]]:
    for sample in record.rope_samples:
        cloud = messages.point_cloud(
            sample.link_centres_in_world, time_ns=sample.log_time_ns, frame_id=topics.WORLD_FRAME
        )
        yield topics.ROPE_LINKS, cloud, sample.log_time_ns
