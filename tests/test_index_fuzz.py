"""Fuzzing the indexer's MCAP and protobuf parsers (`knotlog.schemas.mcapio.file`, `decode`):
real episode files, mutated, are indexed without a crash, within a memory bound, and
never as clean when the mcap library finds them damaged (`fuzz_support.check`)."""

from __future__ import annotations

import contextlib
import io
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest
from fuzz_inputs import Generated, generated, mutated, mutations
from fuzz_support import Budget, budgets, check
from hypothesis import given
from hypothesis import strategies as st
from index_support import rewritten, rows
from mcap.writer import CompressionType, IndexType
from mcap_layout import Layout, layout, without_crcs

from knotlog.cli import main
from knotlog.schemas import topics


@dataclass(frozen=True)
class Episode:
    data: bytes
    fields: Layout
    without_crcs: bytes


class Variants(dict[str, Episode]):
    def __repr__(self) -> str:  # hypothesis shows the arguments of a failing example
        return f"<episode files: {', '.join(self)}>"


_CRCS = {"enable_crcs": True, "enable_data_crcs": True}
_IMAGES = (topics.CAMERA_COLOR.name, topics.CAMERA_DEPTH.name)


@pytest.fixture(scope="session")
def episodes(recorded_one_worker: Path) -> Variants:
    """The recording's smallest episode file as recorded (zstd chunks, with images), and
    written again without its images (smaller: more inputs a second) with zstd, lz4 and
    no compression, and without message indexes and statistics."""
    path = min(recorded_one_worker.glob("episode-*.mcap"), key=lambda p: p.stat().st_size)
    recorded = path.read_bytes()
    files = {
        "recorded": recorded,
        "zstd": rewritten(recorded, dropped=_IMAGES, **_CRCS),
        "uncompressed": rewritten(
            recorded, dropped=_IMAGES, compression=CompressionType.NONE, **_CRCS
        ),
        "lz4": rewritten(recorded, dropped=_IMAGES, compression=CompressionType.LZ4, **_CRCS),
        "no message index": rewritten(
            recorded,
            dropped=_IMAGES,
            index_types=IndexType.CHUNK | IndexType.METADATA,
            use_statistics=False,
            **_CRCS,
        ),
    }
    return Variants(
        {name: Episode(data, layout(data), without_crcs(data)) for name, data in files.items()}
    )


@pytest.mark.parametrize("budget", budgets(short=150, long=40_000))
@pytest.mark.parametrize("crcs", [True, False], ids=["crcs", "crcs zeroed"])
def test_damaged_episode_files_are_rows_or_error_rows(
    budget: Budget, crcs: bool, episodes: Variants
) -> None:
    """With their CRCs, damage is seen by a CRC check (or the file is cut short); with them
    zeroed ("not computed"), it reaches the parsers."""

    @budget
    @given(data=st.data())
    def damaged(data: st.DataObject) -> None:
        episode = episodes[data.draw(st.sampled_from(sorted(episodes)))]
        base = episode.data if crcs else episode.without_crcs
        changes = data.draw(mutations(len(base), episode.fields))
        clouds = data.draw(st.booleans())
        check(mutated(base, episode.fields, changes), budget.run, crcs=crcs, clouds=clouds)

    damaged()


@pytest.mark.parametrize("budget", budgets(short=200, long=30_000))
def test_generated_files_with_hostile_fields_are_rows_or_error_rows(budget: Budget) -> None:
    @budget
    @given(file=generated(), clouds=st.booleans())
    def hostile(file: Generated, clouds: bool) -> None:
        check(file.file(), budget.run, crcs=False, clouds=clouds)

    hostile()


@pytest.mark.parametrize("budget", budgets(short=3, long=20))  # a `knotlog index` each
def test_index_of_a_folder_with_damaged_files_indexes_the_rest(
    budget: Budget, episodes: Variants, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """`knotlog index` of a folder of the recorded file and three damaged ones (CRCs kept
    or zeroed, or generated): it exits 0, warns in one line per damaged file, and every
    file is an `episodes` row or an `index_errors` row."""

    @budget
    @given(data=st.data())
    def folder(data: st.DataObject) -> None:
        _index_folder(data, episodes, tmp_path_factory.mktemp("index"))

    folder()


def _index_folder(data: st.DataObject, episodes: Variants, folder: Path) -> None:
    (folder / "episode-0.mcap").write_bytes(episodes["recorded"].data)
    for i in range(1, 4):
        if i == 3:
            damaged = data.draw(generated()).file()
        else:
            episode = episodes[data.draw(st.sampled_from(sorted(episodes)))]
            base = episode.data if i == 1 else episode.without_crcs
            changes = data.draw(mutations(len(base), episode.fields))
            damaged = mutated(base, episode.fields, changes)
        (folder / f"episode-{i}.mcap").write_bytes(damaged)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["index", str(folder), "--progress", "never"])
    assert code == 0, err.getvalue()
    assert all(line.startswith("knotlog: warning: ") for line in err.getvalue().splitlines())
    db = folder / "index.duckdb"
    paths = rows(db, "SELECT path FROM episodes UNION ALL SELECT path FROM index_errors")
    assert sorted(p for (p,) in paths) == [f"episode-{i}.mcap" for i in range(4)]
    assert ("episode-0.mcap",) in rows(db, "SELECT path FROM episodes WHERE status = 'ok'")
    shutil.rmtree(folder)
