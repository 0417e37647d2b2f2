"""The index's tables: their DuckDB definitions and the Arrow schemas rows are built in.

Every table but `index_errors` is keyed by `episode_id`, a number the indexer gives each
episode file (kept when the file is re-indexed). Arrow schemas list the columns in table
order, so `INSERT INTO t SELECT * FROM arrow_table` needs no column list.

A table's `added` columns came after its first layout: they are its last columns, they
may be NULL, and an index made before them gets them in place (`upgrade`), its rows NULL
there, rather than being rebuilt as an index of another `INDEX_FORMAT` is.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import pyarrow as pa


@dataclass(frozen=True)
class Table:
    name: str
    about: str  # what a row is, in one line (`knotlog query --help` lists it)
    schema: pa.Schema
    sql_types: tuple[str, ...]  # DuckDB type of each column, in schema order
    added: int = 0  # the last `added` columns came after the table's first layout

    def ddl(self) -> str:
        columns = ", ".join(
            f"{field.name} {sql}" for field, sql in zip(self.schema, self.sql_types, strict=True)
        )
        return f"CREATE TABLE IF NOT EXISTS {self.name} ({columns})"

    def upgrade(self, existing: Collection[str]) -> list[str]:
        """The statements that add the `added` columns a table of `existing` columns lacks,
        in order, so that its columns end up in schema order."""
        first = len(self.schema) - self.added
        added = zip(self.schema.names[first:], self.sql_types[first:], strict=True)
        return [
            f"ALTER TABLE {self.name} ADD COLUMN {name} {sql}"
            for name, sql in added
            if name not in existing
        ]

    def empty(self) -> pa.Table:
        return self.schema.empty_table()


def _table(
    name: str,
    about: str,
    *columns: tuple[str, pa.DataType, str],
    added: tuple[tuple[str, pa.DataType, str], ...] = (),
) -> Table:
    every = (*columns, *added)
    schema = pa.schema([pa.field(column, kind) for column, kind, _ in every])
    return Table(name, about, schema, tuple(sql for _, _, sql in every), len(added))


_ID = ("episode_id", pa.int64(), "BIGINT NOT NULL")
_STEP = ("step", pa.int32(), "INTEGER NOT NULL")

EPISODES = _table(
    "episodes",
    "one row per episode file: path, content hash, seed, versions, settings, steps, knot "
    "tied, the guard it ran with",
    ("episode_id", pa.int64(), "BIGINT NOT NULL"),
    ("path", pa.string(), "VARCHAR NOT NULL"),
    ("size_bytes", pa.int64(), "BIGINT NOT NULL"),
    ("mtime_ns", pa.int64(), "BIGINT NOT NULL"),
    ("content_hash", pa.string(), "VARCHAR NOT NULL"),
    ("status", pa.string(), "VARCHAR NOT NULL"),
    ("seed", pa.int64(), "BIGINT"),
    ("base_seed", pa.int64(), "BIGINT"),
    ("episode_index", pa.int32(), "INTEGER"),
    ("software_version", pa.string(), "VARCHAR"),
    ("schema_version", pa.int32(), "INTEGER"),
    ("simulator", pa.string(), "VARCHAR"),
    ("images", pa.bool_(), "BOOLEAN"),
    ("n_steps", pa.int32(), "INTEGER NOT NULL"),
    ("n_messages", pa.int64(), "BIGINT NOT NULL"),
    ("start_ns", pa.int64(), "BIGINT"),
    ("end_ns", pa.int64(), "BIGINT"),
    ("duration_s", pa.float64(), "DOUBLE"),
    ("knot_tied", pa.bool_(), "BOOLEAN"),
    ("clouds", pa.bool_(), "BOOLEAN NOT NULL"),
    ("episode_settings", pa.string(), "VARCHAR"),
    ("camera_intrinsics", pa.string(), "VARCHAR"),
    ("camera_pose", pa.string(), "VARCHAR"),
    added=(  # the `guard` metadata key's (knotlog record --guard); NULL unguarded
        ("guard_model_sha256", pa.string(), "VARCHAR"),
        ("guard_kind", pa.string(), "VARCHAR"),
        ("guard_candidates", pa.int32(), "INTEGER"),
        ("guard_threshold", pa.float64(), "DOUBLE"),
    ),
)

STEPS = _table(
    "steps",
    "one row per step: attempted primitive, label (failure or the primitive), reason, "
    "crossings, the guard's choice",
    _ID,
    _STEP,
    ("attempted", pa.string(), "VARCHAR NOT NULL"),
    ("label", pa.string(), "VARCHAR NOT NULL"),
    ("reason", pa.string(), "VARCHAR NOT NULL"),
    ("crossings_before", pa.string(), "VARCHAR NOT NULL"),
    ("crossings_after", pa.string(), "VARCHAR NOT NULL"),
    ("overhand", pa.bool_(), "BOOLEAN NOT NULL"),
    ("start_ns", pa.int64(), "BIGINT NOT NULL"),
    ("end_ns", pa.int64(), "BIGINT NOT NULL"),
    ("n_scene_points", pa.int32(), "INTEGER"),
    added=(  # the step result's GuardChoice; NULL for a step recorded unguarded
        ("guard_chosen", pa.int32(), "INTEGER"),
        ("guard_predicted", pa.string(), "VARCHAR"),
        ("guard_probability", pa.float64(), "DOUBLE"),
        ("guard_candidates", pa.int32(), "INTEGER"),
        ("guard_candidate_probabilities", pa.list_(pa.float64()), "DOUBLE[]"),
    ),
)

TRAJECTORIES = _table(
    "trajectories",
    "gripper poses, 60 Hz while a plan runs: position, orientation, jaws closed, aperture",
    _ID,
    _STEP,
    ("gripper", pa.string(), "VARCHAR NOT NULL"),
    ("time_ns", pa.int64(), "BIGINT NOT NULL"),
    *((axis, pa.float64(), "DOUBLE NOT NULL") for axis in ("x", "y", "z", "qx", "qy", "qz", "qw")),
    ("closed", pa.bool_(), "BOOLEAN"),
    ("aperture_m", pa.float64(), "DOUBLE"),
)

CHANNELS = _table(
    "channels",
    "one row per file and topic: schema, encodings, message count",
    _ID,
    ("topic", pa.string(), "VARCHAR NOT NULL"),
    ("schema_name", pa.string(), "VARCHAR NOT NULL"),
    ("schema_encoding", pa.string(), "VARCHAR NOT NULL"),
    ("message_encoding", pa.string(), "VARCHAR NOT NULL"),
    ("message_count", pa.int64(), "BIGINT NOT NULL"),
)

POINT = pa.list_(pa.float32(), 3)  # one x, y, z point: DuckDB FLOAT[3]
CLOUDS = _table(
    "clouds",
    "each step's scene cloud as points (only with knotlog index --clouds)",
    _ID,
    _STEP,
    ("time_ns", pa.int64(), "BIGINT NOT NULL"),
    ("n_points", pa.int32(), "INTEGER NOT NULL"),
    ("points", pa.list_(POINT), "FLOAT[3][] NOT NULL"),
)

INDEX_ERRORS = _table(
    "index_errors",
    "files that could not be indexed and links not followed: kind, message",
    ("path", pa.string(), "VARCHAR NOT NULL"),
    ("kind", pa.string(), "VARCHAR NOT NULL"),
    ("message", pa.string(), "VARCHAR NOT NULL"),
    ("size_bytes", pa.int64(), "BIGINT NOT NULL"),
    ("mtime_ns", pa.int64(), "BIGINT NOT NULL"),
    ("content_hash", pa.string(), "VARCHAR"),
)

# The layout of the index's tables and the way files are read into them: an index of
# another format is rebuilt from the files on the next `knotlog index`.
INDEX_FORMAT = "1"
INDEX_INFO_DDL = "CREATE TABLE IF NOT EXISTS index_info (key VARCHAR NOT NULL, value VARCHAR)"
INDEX_INFO_ABOUT = "the index's settings: its format (an index of another is rebuilt)"

# Tables of an episode's rows, children first (the order rows are deleted in).
EPISODE_TABLES: tuple[Table, ...] = (STEPS, TRAJECTORIES, CHANNELS, CLOUDS, EPISODES)
ALL_TABLES: tuple[Table, ...] = (*EPISODE_TABLES, INDEX_ERRORS)

# Kinds of `index_errors` rows.
LINK_KIND = "link"  # a symbolic link not followed: dangling, a loop, or to a folder
ERROR_KINDS = (
    "empty",  # a file of zero bytes
    "not_mcap",  # no MCAP magic at the start
    "crc",  # a CRC check failed (data section, summary or a chunk)
    "corrupt",  # MCAP records that cannot be parsed
    "truncated",  # cut short before anything of the episode could be read
    "not_knotlog",  # a valid MCAP file that is not a knotlog episode
    "schema_version",  # a knotlog episode of another schema version
    "unreadable",  # the file could not be read (permissions, I/O error)
    LINK_KIND,
)
