"""Tests for the `knotlog` program: usage errors, --version, and `simulate`'s output
(against a fake episode iterator, so that no physics runs)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from importlib.metadata import version

import numpy as np
import pytest
from knotlog_runner import run_knotlog

from knotlog import cli
from knotlog.recorder import commands as recorder_commands
from knotlog.recorder.exceptions import InvalidSettingError
from knotlog.recorder.records import StepRecord, StepResult
from knotlog.recorder.settings import EpisodeSettings
from knotlog.schemas.labels import LABEL_FAILURE

FIELDS = [
    "episode",
    "step",
    "attempted",
    "label",
    "reason",
    "crossings_before",
    "crossings_after",
    "overhand",
]


def knotlog(*args: str) -> subprocess.CompletedProcess[str]:
    return run_knotlog(*args, timeout=60)


def fake_record(seed: int, step: int) -> StepRecord:
    failed = step == 1
    result = StepResult(
        episode=seed,
        step=step,
        attempted="make_loop",
        label=LABEL_FAILURE if failed else "make_loop",
        reason="slipped" if failed else "ok",
        crossings_before="",
        crossings_after="ou",
        overhand=step == 2,
        start_time_ns=step * 1_000,
        end_time_ns=step * 1_000 + 500,
    )
    return StepRecord(result, np.zeros((0, 3), dtype=np.float32), (), ())


class FakeEpisodes:
    """Stands in for `knotlog.recorder.episode.iter_episodes`: two episodes of three steps."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, EpisodeSettings, int | None, int | None]] = []

    def __call__(
        self,
        base_seed: int,
        settings: EpisodeSettings,
        *,
        steps: int | None,
        episodes: int | None,
        guard: object = None,
    ) -> Iterator[tuple[int, Iterator[StepRecord]]]:
        assert guard is None
        self.calls.append((base_seed, settings, steps, episodes))
        for index in range(2):
            seed = base_seed * 100_000 + index
            yield seed, (fake_record(seed, step) for step in range(3))


@pytest.fixture
def fake_episodes(monkeypatch: pytest.MonkeyPatch) -> FakeEpisodes:
    fake = FakeEpisodes()
    monkeypatch.setattr(recorder_commands, "iter_episodes", fake)
    return fake


@pytest.mark.parametrize(
    ("args", "offending"),
    [
        (["--steps", "-1"], "-1"),
        (["--steps", "0"], "0"),
        (["--episodes", "-3"], "-3"),
        (["--noise", "1.5"], "1.5"),
        (["--noise", "-0.1"], "-0.1"),
        (["--noise", "abc"], "abc"),
        (["--bogus"], "--bogus"),
        (["--steps", "3", "--episodes", "2"], "--episodes"),
        (["--format", "xml"], "xml"),
    ],
)
def test_an_invalid_argument_exits_2_with_one_line_naming_it(
    args: list[str], offending: str
) -> None:
    done = knotlog("simulate", *args)
    assert done.returncode == 2
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("knotlog: error: ")
    assert offending in lines[0]
    assert done.stdout == ""


def test_version_prints_the_package_version() -> None:
    done = knotlog("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == f"knotlog {version('knotlog')}"


def test_jsonl_prints_exactly_the_eight_fields_per_step_and_the_summary_on_stderr(
    fake_episodes: FakeEpisodes, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["simulate", "--episodes", "2", "--format", "jsonl", "--seed", "4"]) == 0
    out, err = capsys.readouterr()
    rows = [json.loads(line) for line in out.splitlines()]
    assert len(rows) == 6
    assert all(list(row) == FIELDS for row in rows)
    assert rows[0]["episode"] == 400_000 and rows[1]["label"] == LABEL_FAILURE
    assert "steps         6" in err and "episodes      2" in err
    assert "failure rate  33.3%" in err and "knots tied    2" in err
    assert fake_episodes.calls[0][0] == 4


def test_table_prints_the_header_the_rows_and_the_summary_on_stdout(
    fake_episodes: FakeEpisodes, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["simulate", "--format", "table"]) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert lines[0].split() == FIELDS
    assert len(lines[1].split()) == len(FIELDS)
    assert "make_loop" in out and "steps/s" in out
    assert err == ""


def test_steps_default_to_300_and_settings_take_the_noise_options(
    fake_episodes: FakeEpisodes, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["simulate", "--noise", "0.25", "--depth-noise", "0.01"]) == 0
    assert cli.main(["simulate", "--episodes", "5"]) == 0
    (_, settings, steps, episodes), (_, defaults, steps_2, episodes_2) = fake_episodes.calls
    assert (steps, episodes, steps_2, episodes_2) == (300, None, None, 5)
    assert (settings.noise, settings.depth_noise_m) == (0.25, 0.01)
    assert defaults == EpisodeSettings()


def test_simulate_cuts_episodes_after_max_steps_as_record_does(
    fake_episodes: FakeEpisodes, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["simulate", "--episodes", "1", "--max-steps", "2"]) == 0
    ((_, settings, _, _),) = fake_episodes.calls
    assert settings == EpisodeSettings(max_steps=2)
    assert knotlog("simulate", "--max-steps", "0").returncode == 2


def test_a_knotlog_error_while_running_is_one_line_and_exit_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def failing(*_: object, **__: object) -> Iterator[tuple[int, Iterator[StepRecord]]]:
        raise InvalidSettingError("noise", 3.0, "a number in [0, 1]")

    monkeypatch.setattr(recorder_commands, "iter_episodes", failing)
    assert cli.main(["simulate", "--format", "jsonl"]) == 1
    assert capsys.readouterr().err == "knotlog: invalid noise 3.0: expected a number in [0, 1]\n"


def test_an_interrupt_prints_interrupted_and_exits_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(*_: object, **__: object) -> Iterator[tuple[int, Iterator[StepRecord]]]:
        raise KeyboardInterrupt

    monkeypatch.setattr(recorder_commands, "iter_episodes", interrupted)
    assert cli.main(["simulate", "--format", "jsonl"]) == 130
    assert capsys.readouterr().err == "knotlog: interrupted\n"


def test_a_simulator_that_cannot_be_imported_is_reported_in_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "knotlog.recorder.episode", None)
    assert cli.main(["simulate", "--episodes", "1"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("knotlog: cannot load the simulator: ") and err.count("\n") == 1
