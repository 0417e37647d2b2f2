"""Reads one episode file back: checks that it is a complete knotlog episode, then gives
its metadata, its step results and per-topic statistics (`knotlog info`, `--resume`).

Any file that is not a finished knotlog episode raises `EpisodeFileError`, whose
message is one line naming the file and what is wrong with it.
"""

from __future__ import annotations

import itertools
import os
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from google.protobuf.message import DecodeError, Message
from mcap.reader import NonSeekingReader, SeekingReader

from knotlog.core.errors import KnotlogError
from knotlog.schemas import SCHEMA_VERSION, topics
from knotlog.schemas.generated.knotlog.episode_info_pb2 import EpisodeInfo
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult
from knotlog.schemas.message_classes import MESSAGE_CLASSES

MCAP_MAGIC = b"\x89MCAP0\r\n"


class EpisodeFileError(KnotlogError):
    def __init__(self, path: Path | str, why: str) -> None:
        self.path, self.why = Path(path), why
        super().__init__(f"{path}: {why}")


@dataclass(frozen=True)
class TopicSummary:
    topic: str
    schema: str
    messages: int
    first_ns: int
    last_ns: int
    median_period_ns: int | None  # between consecutive messages; None below 2 messages


class EpisodeReader:
    """A finished episode file, open for reading: `with EpisodeReader(path) as log: ...`.

    Opening checks the MCAP magic at both ends, the summary, the `episode` metadata and
    the schema version; with `verify` (the default) it also reads the whole file once,
    checking every chunk's CRC and the data section's."""

    def __init__(self, path: Path | str, *, verify: bool = True) -> None:
        self.path = Path(path)
        self._verify = verify
        self._file: IO[bytes] | None = None
        self._reader: SeekingReader | None = None
        self._summary: Any = None
        self.metadata: dict[str, str] = {}
        self.size_bytes = 0

    def __enter__(self) -> EpisodeReader:
        try:
            self._file = open(self.path, "rb")  # closed by __exit__
        except OSError as e:
            raise EpisodeFileError(self.path, f"cannot open: {e.strerror or e}") from e
        try:
            self._check()
        except BaseException:
            self._file.close()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    # -- opening ----------------------------------------------------------------------

    def _check(self) -> None:
        file = self._stream()
        self.size_bytes = os.fstat(file.fileno()).st_size
        if file.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise EpisodeFileError(self.path, "not an MCAP file")
        file.seek(-len(MCAP_MAGIC), os.SEEK_END)
        if self.size_bytes < 2 * len(MCAP_MAGIC) or file.read() != MCAP_MAGIC:
            raise EpisodeFileError(self.path, self._truncated())
        file.seek(0)
        try:
            reader = SeekingReader(file, validate_crcs=True)
            summary = reader.get_summary()
        except Exception as e:
            raise EpisodeFileError(self.path, f"corrupt MCAP footer or summary ({e})") from e
        if summary is None or summary.statistics is None:
            raise EpisodeFileError(self.path, "MCAP file without summary: not a knotlog episode")
        self._reader, self._summary = reader, summary
        try:
            records = [m for m in reader.iter_metadata() if m.name == topics.METADATA_NAME]
        except Exception as e:
            raise EpisodeFileError(self.path, f"corrupt metadata ({e})") from e
        if not records:
            raise EpisodeFileError(
                self.path, f"not a knotlog episode (no {topics.METADATA_NAME!r} metadata record)"
            )
        self.metadata = dict(records[0].metadata)
        version = self.metadata.get("schema_version", "")
        if version != str(SCHEMA_VERSION):
            raise EpisodeFileError(
                self.path,
                f"knotlog schema version {version or '?'}, this knotlog reads {SCHEMA_VERSION}",
            )
        schemas = {ch.topic: summary.schemas[ch.schema_id].name for ch in self._channels()}
        if schemas.get(topics.STEP_RESULT.name) != topics.STEP_RESULT.schema:
            raise EpisodeFileError(
                self.path, f"not a knotlog episode (no {topics.STEP_RESULT.name} channel)"
            )
        if self._verify:
            self.verify()

    def _truncated(self) -> str:
        """Why a file without its closing magic is unreadable, and what is left of it."""
        file = self._stream()
        file.seek(0)
        steps = 0
        try:
            for _, channel, _ in NonSeekingReader(file).iter_messages(log_time_order=False):
                steps += channel.topic == topics.STEP_RESULT.name
        except Exception:
            pass
        noun = "step" if steps == 1 else "steps"
        return f"truncated or unfinished MCAP file (no footer; {steps} complete {noun} readable)"

    def verify(self) -> None:
        """Read every record, checking chunk CRCs and the data section CRC."""
        file = self._stream()
        file.seek(0)
        try:
            for _ in NonSeekingReader(file, validate_crcs=True).iter_messages(log_time_order=False):
                pass
        except Exception as e:
            raise EpisodeFileError(self.path, f"corrupt MCAP data ({type(e).__name__}: {e})") from e

    def _stream(self) -> IO[bytes]:
        if self._file is None:
            raise RuntimeError(f"{self.path} is not open")
        return self._file

    def _seeking(self) -> SeekingReader:
        if self._reader is None:
            raise RuntimeError(f"{self.path} is not open")
        return self._reader

    def _channels(self) -> list[Any]:
        return list(self._summary.channels.values())

    # -- what is in it ----------------------------------------------------------------

    @property
    def seed(self) -> int:
        return int(self.metadata["seed"])

    @property
    def start_ns(self) -> int:
        return int(self._summary.statistics.message_start_time)

    @property
    def end_ns(self) -> int:
        return int(self._summary.statistics.message_end_time)

    @property
    def message_count(self) -> int:
        return int(self._summary.statistics.message_count)

    @property
    def chunk_count(self) -> int:
        return int(self._summary.statistics.chunk_count)

    def raw_messages(
        self, topic_names: Iterable[str] | None = None
    ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, payload) in log-time order."""
        names = None if topic_names is None else list(topic_names)
        found = self._seeking().iter_messages(topics=names)
        while True:
            try:  # the summary's chunk index is the file's word: it can point anywhere
                _, channel, message = next(found)
            except StopIteration:
                return
            except Exception as e:
                why = f"corrupt MCAP data ({type(e).__name__}: {e})"
                raise EpisodeFileError(self.path, why) from e
            yield channel.topic, int(message.log_time), bytes(message.data)

    def decoded(self, topic: topics.Topic) -> Iterator[tuple[int, Message]]:
        """(log time ns, message) of one topic, decoded with knotlog's classes."""
        cls = MESSAGE_CLASSES[topic.schema]
        for _, time_ns, data in self.raw_messages([topic.name]):
            try:
                decoded = cls.FromString(data)
            except DecodeError as e:
                raise EpisodeFileError(self.path, f"undecodable {topic.name} message") from e
            yield time_ns, decoded

    def step_results(self) -> list[StepResult]:
        return [m for _, m in self.decoded(topics.STEP_RESULT) if isinstance(m, StepResult)]

    def episode_info(self) -> EpisodeInfo | None:
        found = [m for _, m in self.decoded(topics.EPISODE_INFO) if isinstance(m, EpisodeInfo)]
        return found[-1] if found else None

    def topic_summaries(self) -> list[TopicSummary]:
        """Per channel, in channel-id order: message count, first/last time, median period."""
        times: dict[str, list[int]] = defaultdict(list)
        for topic, time_ns, _ in self.raw_messages():
            times[topic].append(time_ns)
        out = []
        for channel in self._channels():
            stamps = times.get(channel.topic, [])
            periods = sorted(b - a for a, b in itertools.pairwise(stamps))
            out.append(
                TopicSummary(
                    topic=channel.topic,
                    schema=self._summary.schemas[channel.schema_id].name,
                    messages=len(stamps),
                    first_ns=stamps[0] if stamps else 0,
                    last_ns=stamps[-1] if stamps else 0,
                    median_period_ns=periods[len(periods) // 2] if periods else None,
                )
            )
        return out
