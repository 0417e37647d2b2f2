"""One episode file, read: the knotlog layer above the MCAP layer (`knotlog.schemas.mcapio`),
used by `knotlog info` and `record --resume`, the index, the features, `predict` and
review.

`EpisodeFile(data)` parses a file's content and checks, in one place and with one set of
messages, that it is a knotlog episode of this schema version; anything else raises
`DamagedFileError`, whose `kind` is one of the index's error kinds. `EpisodeFile.open(path)`
reads a file first and raises `EpisodeFileError` (a one-line `KnotlogError` naming the
file) instead, as `EpisodeFile.named(data, path)` does for content read elsewhere (a Ray
driver's bytes); with `finished` it also refuses a file cut short. `columns(topics)` reads
the messages of some topics in bulk (every chunk decompressed and CRC-checked once); a
file cut short gives those of its complete chunks.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from google.protobuf.message import DecodeError

from knotlog.core.errors import KnotlogError
from knotlog.schemas import SCHEMA_VERSION, topics
from knotlog.schemas.episode_columns import Column
from knotlog.schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.mcapio.damage import DamagedFileError
from knotlog.schemas.mcapio.file import ChannelInfo, Data, McapFile, Messages
from knotlog.schemas.mcapio.spans import NO_SPANS


class EpisodeFileError(KnotlogError):
    """Why the episode file at `path` cannot be read: `kind` as `DamagedFileError`'s."""

    def __init__(self, path: Path | str, why: str, *, kind: str) -> None:
        self.path, self.why, self.kind = Path(path), why, kind
        super().__init__(f"{path}: {why}")


@dataclass(frozen=True)
class Columns:
    """The messages of some topics of one file, by topic; every channel's message count."""

    messages: Messages
    ids: dict[str, int]  # topic -> channel id, of the topics read that the file has

    def __call__(self, topic: topics.Topic | str) -> Column:
        channel_id = self.ids.get(_name(topic), -1)
        return Column(self.messages.data, self.messages.spans.get(channel_id, NO_SPANS))


@dataclass(frozen=True)
class Statistics:
    counts: dict[int, int]  # channel id -> messages
    messages: int
    start_ns: int
    end_ns: int


class EpisodeFile:
    """A knotlog episode file's content, checked: `with EpisodeFile(data) as episode: ...`,
    or `with EpisodeFile.open(path) as episode: ...`, which turns a `DamagedFileError` or
    an undecodable message met inside the block into an `EpisodeFileError`."""

    def __init__(self, data: Data, *, finished: bool = False) -> None:
        self.mcap: McapFile = McapFile.parse(data)
        if finished and not self.mcap.complete:
            raise DamagedFileError("truncated", _unfinished(self.mcap))
        self.metadata: dict[str, str] = _checked_metadata(self.mcap)
        self.size_bytes = len(data)
        self.path: Path | None = None

    @classmethod
    def open(cls, path: Path | str, *, finished: bool = False) -> EpisodeFile:
        """The episode file at `path`; `EpisodeFileError` when it cannot be read as one.
        `finished`: refuse a file cut short (no MCAP footer)."""
        return cls.named(file_content(path), path, finished=finished)

    @classmethod
    def named(cls, data: Data, path: Path | str, *, finished: bool = False) -> EpisodeFile:
        """The content `data` of the episode file at `path` (read there, or elsewhere and
        sent here), its errors `EpisodeFileError`s naming `path`, as with `open`."""
        try:
            episode = cls(data, finished=finished)
        except DamagedFileError as e:
            raise EpisodeFileError(path, e.message, kind=e.kind) from e
        episode.path = Path(path)
        return episode

    def __enter__(self) -> EpisodeFile:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Nothing read from the file is kept: its buffer may be reused for the next file.
        del self.mcap
        if self.path is None or exc is None:
            return
        if isinstance(exc, DamagedFileError):  # what reading it found: named by its file
            raise EpisodeFileError(self.path, exc.message, kind=exc.kind) from exc
        if isinstance(exc, (ValueError, DecodeError)):
            raise EpisodeFileError(self.path, undecodable(exc).message, kind="corrupt") from exc

    @property
    def complete(self) -> bool:
        """False: cut short, read up to its last complete record."""
        return self.mcap.complete

    @property
    def channels(self) -> list[ChannelInfo]:
        """In channel-id order."""
        return sorted(self.mcap.channels.values(), key=lambda c: c.id)

    def columns(self, wanted: Iterable[topics.Topic | str]) -> Columns:
        """The messages of the `wanted` topics (those the file has), by topic or name."""
        file = self.mcap
        if file.statistics is None:
            for ref in file.chunks:
                ref.message_indexes = None  # count every channel's messages by walking
        by_topic = _by_topic(file)
        names = [_name(t) for t in wanted]
        ids = {name: by_topic[name].id for name in names if name in by_topic}
        try:
            found = file.messages(set(ids.values()))
        except (ValueError, IndexError, struct.error) as e:  # DamagedFileError passes through
            raise DamagedFileError("corrupt", f"unparsable chunk ({type(e).__name__}: {e})") from e
        return Columns(found, ids)

    @property
    def summarised(self) -> bool:
        """Whether the file has a summary with statistics (counts and times)."""
        return self.mcap.statistics is not None

    def statistics(self, columns: Columns) -> Statistics:
        """Message counts and times: the summary's, or, without one, what `columns` found."""
        if self.mcap.statistics is not None:
            s = self.mcap.statistics
            counts = dict(s.channel_message_counts)
            return Statistics(counts, s.message_count, s.message_start_time, s.message_end_time)
        found = columns.messages
        seen = [s.times for s in found.spans.values() if len(s.times)]
        return Statistics(
            dict(found.counts),
            sum(found.counts.values()),
            int(min(t.min() for t in seen)) if seen else 0,
            int(max(t.max() for t in seen)) if seen else 0,
        )


def file_content(path: Path | str) -> bytes:
    """The bytes of the file at `path`; an `EpisodeFileError` when it cannot be read."""
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise EpisodeFileError(path, f"cannot open: {e.strerror or e}", kind="unreadable") from e


def step_results(columns: Columns) -> list[StepResult]:
    """The file's step results, in step order (`DecodeError` for an undecodable one)."""
    found = (StepResult.FromString(p) for p in columns(topics.STEP_RESULT).payloads())
    return sorted(found, key=lambda r: r.index)


def episode_infos(columns: Columns) -> list[EpisodeInfo]:
    return [EpisodeInfo.FromString(p) for p in columns(topics.EPISODE_INFO).payloads()]


def undecodable(e: ValueError | DecodeError) -> DamagedFileError:
    """What a message that does not decode makes of its file."""
    return DamagedFileError("corrupt", f"undecodable message ({e})")


def _name(topic: topics.Topic | str) -> str:
    return topic if isinstance(topic, str) else topic.name


def _by_topic(file: McapFile) -> dict[str, ChannelInfo]:
    return {channel.topic: channel for channel in file.channels.values()}


def _checked_metadata(file: McapFile) -> dict[str, str]:
    """The `episode` metadata of a knotlog episode; `DamagedFileError` for any other file."""
    meta = file.metadata.get(topics.METADATA_NAME)
    by_topic = _by_topic(file)
    step_channel = by_topic.get(topics.STEP_RESULT.name)
    step_schema = step_channel.schema_name if step_channel is not None else None
    if meta is None or step_schema != topics.STEP_RESULT.schema:
        if not file.complete and not file.chunks:
            raise DamagedFileError("truncated", "cut short before its first complete chunk")
        described = ", ".join(f"{c.topic} ({c.schema_name or '-'})" for c in by_topic.values())
        raise DamagedFileError(
            "not_knotlog",
            f"MCAP file that is not a knotlog episode (no {topics.METADATA_NAME!r} metadata "
            f"and {topics.STEP_RESULT.name} channel; channels: {described or 'none'})",
        )
    if file.loose_messages:
        raise DamagedFileError(
            "not_knotlog",
            f"MCAP file with {file.loose_messages} messages outside chunks (knotlog writes "
            "its messages in chunks, the only ones knotlog reads)",
        )
    version = meta.get("schema_version", "")
    if version != str(SCHEMA_VERSION):
        raise DamagedFileError(
            "schema_version",
            f"knotlog schema version {version or '?'}, this knotlog reads {SCHEMA_VERSION}",
        )
    return meta


def _unfinished(file: McapFile) -> str:
    """Why a file cut short is not a finished episode, and what is left of it."""
    channel = _by_topic(file).get(topics.STEP_RESULT.name)
    steps = 0
    if channel is not None:
        try:
            steps = file.messages({channel.id}).counts.get(channel.id, 0)
        except (DamagedFileError, ValueError, IndexError, struct.error):
            steps = 0
    noun = "step" if steps == 1 else "steps"
    return f"truncated or unfinished MCAP file (no footer; {steps} complete {noun} readable)"
