"""Per-topic statistics of an episode file, for `knotlog info`: message count, first and
last log time, and the median period between consecutive messages."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from knotlog.schemas.episode_file import EpisodeFile


@dataclass(frozen=True)
class TopicSummary:
    topic: str
    schema: str
    messages: int
    first_ns: int
    last_ns: int
    median_period_ns: int | None  # between consecutive messages; None below 2 messages


def topic_summaries(episode: EpisodeFile) -> list[TopicSummary]:
    """Per channel, in channel-id order (every message read, every chunk CRC-checked)."""
    channels = episode.channels
    columns = episode.columns(c.topic for c in channels)
    out = []
    for channel in channels:
        stamps = np.sort(columns(channel.topic).times).tolist()
        periods = sorted(b - a for a, b in itertools.pairwise(stamps))
        out.append(
            TopicSummary(
                topic=channel.topic,
                schema=channel.schema_name,
                messages=len(stamps),
                first_ns=stamps[0] if stamps else 0,
                last_ns=stamps[-1] if stamps else 0,
                median_period_ns=periods[len(periods) // 2] if periods else None,
            )
        )
    return out
