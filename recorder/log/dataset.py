"""The output folder of `knotlog record`: what it holds, and getting it ready.

A recording owns the files named `episode-<seed>.mcap` and `episode-<seed>.mcap.partial`
in its folder; `--overwrite` and `--resume` delete only those, never anything else.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping
from pathlib import Path

from knotlog.core.errors import KnotlogError
from knotlog.schemas import topics
from knotlog.schemas.episode_file import EpisodeFile, step_results
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

# Same as recorder.episode.EPISODES_PER_BASE_SEED (a test checks), without importing the
# simulator into the process that only schedules.
EPISODES_PER_BASE_SEED = 100_000


def base_and_index(seed: int) -> tuple[int, int]:
    """(base seed, index) of an episode seed: the inverse of `episode_seed`."""
    return divmod(seed, EPISODES_PER_BASE_SEED)


def episode_files(out: Path) -> dict[int, Path]:
    """seed -> path of every finished episode file in `out`."""
    found = {}
    for path in sorted(out.iterdir()) if out.is_dir() else ():
        seed = topics.seed_of_file_name(path.name)
        if seed is not None and path.is_file():
            found[seed] = path
    return found


def partial_files(out: Path) -> list[Path]:
    suffix = topics.FILE_SUFFIX + topics.PARTIAL_SUFFIX
    if not out.is_dir():
        return []
    return sorted(
        p
        for p in out.iterdir()
        if p.name.endswith(suffix)
        and topics.seed_of_file_name(p.name[: -len(topics.PARTIAL_SUFFIX)]) is not None
    )


def remove_partials(out: Path) -> None:
    for path in partial_files(out):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def refuse(out: Path, *, resume: bool, overwrite: bool) -> None:
    """Refuse an `out` that is not a folder, or a non-empty one unless resuming or
    overwriting (`prepare` checks the same; this writes nothing)."""
    if out.exists() and not out.is_dir():
        raise KnotlogError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (resume or overwrite):
        raise KnotlogError(
            f"--out {out} is not empty: pass --resume to complete its recording "
            "or --overwrite to replace its episode files"
        )


def prepare(out: Path, *, resume: bool, overwrite: bool) -> None:
    """Create `out`, or refuse a non-empty one unless resuming or overwriting."""
    refuse(out, resume=resume, overwrite=overwrite)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise KnotlogError(f"cannot create --out {out}: {e.strerror or e}") from e
    if overwrite:
        for path in episode_files(out).values():
            path.unlink()
    remove_partials(out)


def finished_episodes(
    out: Path, *, base_seed: int, expected_metadata: Mapping[str, str]
) -> dict[int, list[StepResult]]:
    """index -> step results of the finished episodes in `out`, checked to belong to this
    recording: base seed, and every metadata value but the seed's own."""
    found: dict[int, list[StepResult]] = {}
    for seed, path in episode_files(out).items():
        base, index = base_and_index(seed)
        if base != base_seed:
            raise KnotlogError(
                f"{path} belongs to base seed {base}, not {base_seed}: "
                "use another --out, or --overwrite"
            )
        with EpisodeFile.open(path, finished=True) as log:
            keys = [*expected_metadata, *topics.OPTIONAL_METADATA_KEYS]
            for key in dict.fromkeys(keys):
                value = expected_metadata.get(key)
                if key in topics.PER_EPISODE_KEYS or log.metadata.get(key) == value:
                    continue
                change = difference(key, log.metadata.get(key), value)
                if key == "platform":
                    raise KnotlogError(
                        f"{path} was recorded on another platform ({change}): complete it where "
                        "it was recorded (the same machine and lock), or use --overwrite"
                    )
                raise KnotlogError(
                    f"{path} was recorded with other settings ({change}): use --overwrite"
                )
            found[index] = step_results(log.columns([topics.STEP_RESULT]))
    return found


def difference(key: str, recorded: str | None, now: str | None) -> str:
    """How a metadata value differs, in a few words: for JSON objects the fields that
    differ (`platform.numpy '2.3.5', now '2.4.6'`), else the two values."""
    if recorded is None:
        return f"{key} not recorded"
    if now is None:
        return f"{key} recorded, now none"
    try:
        old, new = json.loads(recorded), json.loads(now)
    except ValueError:
        old = new = None
    if not (isinstance(old, dict) and isinstance(new, dict)):
        return f"{key} {recorded!r}, now {now!r}"
    old, new = _leaves(key, old), _leaves(key, new)
    changes = [
        f"{field} {_show(old, field)}, now {_show(new, field)}"
        for field in sorted(old.keys() | new.keys())
        if field not in old or field not in new or old[field] != new[field]
    ]
    return "; ".join(changes) or f"{key} {recorded!r}, now {now!r}"


def _leaves(prefix: str, value: dict[str, object]) -> dict[str, object]:
    """A JSON object's values by dotted path, nested objects flattened."""
    out: dict[str, object] = {}
    for name, item in value.items():
        path = f"{prefix}.{name}"
        out.update(_leaves(path, item) if isinstance(item, dict) else {path: item})
    return out


def _show(values: dict[str, object], field: str) -> str:
    if field not in values:
        return "absent"
    value = values[field]
    return repr(value) if isinstance(value, str) else json.dumps(value)


def remove_beyond(out: Path, *, base_seed: int, last_index: int) -> list[Path]:
    """Delete the episode files of this base seed past `last_index`; return them."""
    removed = []
    for seed, path in episode_files(out).items():
        base, index = base_and_index(seed)
        if base == base_seed and index > last_index:
            path.unlink()
            removed.append(path)
    return removed
