"""The one episode-file reader (`knotlog.schemas.episode_file`): a file that is not a
knotlog episode of this schema version gets one message, whichever command reads it;
damage met while reading an opened file names the file; `step_of` places times in steps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from google.protobuf.message import DecodeError
from index_support import not_knotlog_mcap, rewritten, rows
from knotlog_runner import knotlog

from knotlog.schemas.episode_columns import step_of
from knotlog.schemas.episode_file import EpisodeFile, EpisodeFileError
from knotlog.schemas.generated.knotlog.step_result_pb2 import StepResult

CASES = {
    "not_knotlog": lambda _: not_knotlog_mcap(),
    "schema_version": lambda data: rewritten(data, metadata={"schema_version": "99"}),
    "empty": lambda _: b"",
    "not_mcap": lambda _: b"# notes, not a log\n" * 4,
}


@pytest.mark.parametrize("kind", CASES)
def test_a_file_that_is_not_an_episode_of_this_knotlog_gets_one_message_in_every_command(
    kind: str,
    recorded_one_worker: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    folder = tmp_path / "logs"
    folder.mkdir()
    path = folder / "episode-0.mcap"
    path.write_bytes(CASES[kind]((recorded_one_worker / "episode-0.mcap").read_bytes()))
    db = tmp_path / "index.duckdb"
    assert knotlog(capsys, "index", str(folder), "--db", str(db)).code == 0
    ((found_kind, why),) = rows(db, "SELECT kind, message FROM index_errors")
    assert found_kind == kind
    info = knotlog(capsys, "info", str(path))
    review = knotlog(capsys, "review", str(path), "--save", str(tmp_path / "r.rrd"))
    assert info.code == review.code == 1
    assert info.err == review.err == f"knotlog: {path}: {why}\n"


def test_a_message_that_does_not_decode_in_an_opened_file_is_an_error_naming_the_file(
    recorded_one_worker: Path,
) -> None:
    path = recorded_one_worker / "episode-0.mcap"
    with pytest.raises(EpisodeFileError) as caught, EpisodeFile.open(path) as episode:
        assert episode.complete
        StepResult.FromString(b"\xff")  # what a damaged payload does
    assert str(caught.value).startswith(f"{path}: undecodable message (")
    assert caught.value.kind == "corrupt" and isinstance(caught.value.__cause__, DecodeError)


def test_step_of_places_each_time_in_the_step_whose_span_holds_it_ends_included() -> None:
    steps = [
        StepResult(index=0, start_time_ns=10, end_time_ns=20),
        StepResult(index=1, start_time_ns=20, end_time_ns=30),
        StepResult(index=2, start_time_ns=40, end_time_ns=50),
    ]
    times = np.array([5, 10, 15, 20, 30, 35, 40, 50, 51], np.int64)
    assert step_of(steps, times).tolist() == [-1, 0, 0, 1, 1, -1, 2, 2, -1]
    assert step_of([], times).tolist() == [-1] * len(times)
