"""`knotlog review --db FILE --where COND`: every matching step replayed under its own
entity, one after another; bad conditions; predictions from the index's table."""

from __future__ import annotations

import itertools
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import duckdb
import pytest
from index_support import copy_episodes
from knotlog_runner import knotlog
from test_review_episode import read_rrd, verify

from knotlog.analysis.evaluate.table import OOF_DDL
from knotlog.analysis.learn.dataset import content_hash
from knotlog.analysis.model.prediction import PREDICTIONS_DDL
from knotlog.cli import main


@pytest.fixture(scope="module")
def db(recorded_one_worker: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    logs = tmp_path_factory.mktemp("review-index") / "logs"
    copy_episodes(recorded_one_worker, logs)
    path = logs / "index.duckdb"
    assert main(["index", str(logs), "--db", str(path), "--progress", "never"]) == 0
    return path


def _expected(db: Path, where: str) -> list[tuple[int, int]]:
    with duckdb.connect(str(db), read_only=True) as con:
        rows = con.execute(
            f"SELECT episode_id, step FROM steps WHERE {where} ORDER BY episode_id, step"
        ).fetchall()
    return [(int(e), int(s)) for e, s in rows]


def _roots(entities: set[str]) -> set[str]:
    return {e.split("/")[2] for e in entities if e.startswith("/steps/")}


def test_where_replays_each_matching_step_under_its_own_entity(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    where = "step = 1 OR attempted = 'straighten'"
    expected = _expected(db, where)
    assert len(expected) >= 2
    rrd_path = tmp_path / "where.rrd"
    run = knotlog(capsys, "review", "--db", str(db), "--where", where, "--save", str(rrd_path))
    assert run.code == 0, run.err
    assert f"{len(expected)} steps of" in run.out
    verify(rrd_path)
    rrd = read_rrd(rrd_path)
    assert _roots(rrd.entities) == {f"ep{e}_s{s}" for e, s in expected}
    spans = []
    for ordinal, (e, s) in enumerate(expected):
        root = f"/steps/ep{e}_s{s}"
        assert f"{root}/world/rope/links" in rrd.entities
        assert f"{root}/world/grippers/left/jaws" in rrd.entities
        (text,) = [t for _, t in rrd.texts[f"{root}/log"]]
        assert f"episode {e} step {s}: attempted " in text and ", label " in text
        times = rrd.times[f"{root}/world/rope/links"]
        assert set(rrd.steps[f"{root}/world/rope/links"]) == {ordinal}
        spans.append((min(times), max(times)))
    # played one after another: no two steps overlap on sim_time
    assert all(a[1] < b[0] for a, b in itertools.pairwise(spans))


def test_a_bad_where_is_duckdbs_message_on_one_line_and_exit_2(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for where in ("no_such_column = 1", "label = ", "1 = 1; DROP TABLE steps"):
        run = knotlog(
            capsys, "review", "--db", str(db), "--where", where, "--save", str(tmp_path / "x.rrd")
        )
        assert run.code == 2, where
        assert run.err.startswith("knotlog: ") and run.err.count("\n") == 1, run.err
        assert "Traceback" not in run.err
    assert not (tmp_path / "x.rrd").exists()


def test_a_where_matching_nothing_is_one_line_and_exit_1(
    db: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = knotlog(capsys, "review", "--db", str(db), "--where", "label = 'no such label'")
    assert run.code == 1 and run.err.count("\n") == 1 and "no indexed step matches" in run.err


def _writable_copy(db: Path, tmp_path: Path) -> Path:
    """The module's index and its logs copied, so a test may write to the index."""
    shutil.copytree(db.parent, tmp_path / "logs")
    return tmp_path / "logs" / db.name


def _review_steps(
    capsys: pytest.CaptureFixture[str], db: Path, steps: Sequence[tuple[int, int]], says: str
) -> Any:
    """The recording `review --where` makes of the (episode_id, step) pairs `steps`, once
    its summary line has said `says`."""
    rrd = db.parent / "steps.rrd"
    where = "(episode_id, step) IN (" + ", ".join(f"({e}, {s})" for e, s in steps) + ")"
    run = knotlog(capsys, "review", "--db", str(db), "--where", where, "--save", str(rrd))
    assert run.code == 0, run.err
    assert says in run.out
    return read_rrd(rrd)


def test_predictions_in_the_index_are_shown_right_or_wrong(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copied = _writable_copy(db, tmp_path)
    with duckdb.connect(str(copied)) as con:
        steps = con.execute("SELECT episode_id, step, label FROM steps ORDER BY 1, 2").fetchall()
        con.execute(PREDICTIONS_DDL)
        (e0, s0, label0), (e1, s1, label1) = steps[0], steps[1]
        wrong = "failure" if label1 != "failure" else "straighten"
        con.execute(
            "INSERT INTO predictions VALUES ('m1', ?, ?, ?, 0.8), ('m1', ?, ?, ?, 0.3)",
            [e0, s0, label0, e1, s1, wrong],
        )
    says = "predictions of the index's predictions table (no out-of-fold tsc predictions): "
    rrd = _review_steps(capsys, copied, [(e0, s0), (e1, s1)], says + "1 right, 1 wrong")
    (first,) = [t for _, t in rrd.texts[f"/steps/ep{e0}_s{s0}/log"]]
    (second,) = [t for _, t in rrd.texts[f"/steps/ep{e1}_s{s1}/log"]]
    assert first.endswith(f"predicted {label0} (confidence 0.80): right")
    assert second.endswith(f"predicted {wrong} (confidence 0.30): wrong")


def test_an_episode_reviewed_with_its_index_takes_the_indexs_predictions(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copied = _writable_copy(db, tmp_path)
    with duckdb.connect(str(copied)) as con:
        episode_id, path, step, label = con.execute(
            "SELECT e.episode_id, e.path, s.step, s.label FROM steps s JOIN episodes e "
            "USING (episode_id) ORDER BY 1, 3 LIMIT 1"
        ).fetchone() or (0, "", 0, "")
        con.execute(
            "CREATE TABLE predictions AS SELECT 'm' AS model_hash, ?::BIGINT AS episode_id, "
            "?::INTEGER AS step, ? AS predicted, 0.5::DOUBLE AS confidence",
            [episode_id, step, label],
        )
    rrd_path = tmp_path / "one.rrd"
    run = knotlog(
        capsys, "review", str(copied.parent / path), "--db", str(copied), "--save", str(rrd_path)
    )
    assert run.code == 0, run.err
    texts = [t for _, t in read_rrd(rrd_path).texts["/log"]]
    assert texts[0].startswith(f"episode {episode_id} step {step}: ")
    assert texts[0].endswith("(confidence 0.50): right")


def test_a_trained_model_file_gives_every_replayed_step_a_prediction(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copied, model = _writable_copy(db, tmp_path), tmp_path / "traj.knotlog-model"
    assert knotlog(capsys, "features", "--db", str(copied), "--kind", "traj").code == 0
    trained = knotlog(
        capsys, "train", "--db", str(copied), "--features", "traj", "--out", str(model)
    )
    if trained.code != 0:
        pytest.skip(f"the small recording trains no model: {trained.err.strip()}")
    rrd_path = tmp_path / "model.rrd"
    run = knotlog(
        capsys,
        "review",
        "--db",
        str(copied),
        "--where",
        "true",
        "--model",
        str(model),
        "--save",
        str(rrd_path),
    )
    assert run.code == 0, run.err
    assert "predictions in-sample (the model's training steps): " in run.out
    assert ", 0 none" in run.out
    rrd = read_rrd(rrd_path)
    texts = [t for e, lines in rrd.texts.items() if e.endswith("/log") for _, t in lines]
    assert len(texts) == len(_expected(db, "true"))
    assert all("; predicted " in t and t.endswith((": right", ": wrong")) for t in texts)


def test_out_of_fold_predictions_in_the_index_are_shown_instead_and_named(
    db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copied = _writable_copy(db, tmp_path)
    with duckdb.connect(str(copied)) as con:
        steps = con.execute(
            "SELECT episode_id, step, attempted, label FROM steps ORDER BY 1, 2"
        ).fetchall()
        dataset_hash = content_hash(con)
        con.execute(PREDICTIONS_DDL)
        con.execute(OOF_DDL)
        for (e, s, attempted, label), right in zip(steps[:2], (True, False), strict=True):
            predicted = label if right else ("failure" if label != "failure" else "straighten")
            con.execute(
                "INSERT INTO predictions VALUES ('m1', ?, ?, ?, 0.9)", [e, s, label]
            )  # the model's own: right, in-sample
            for repeat in (0, 1):
                con.execute(
                    "INSERT INTO oof_predictions VALUES ('s1', ?, 'tsc', ?, ?, ?, ?, ?, ?, ?, "
                    "0.6, 0.1)",
                    [dataset_hash, repeat, e, s, attempted, label, predicted, right],
                )
    (e0, s0, *_), (e1, s1, *_) = steps[:2]
    says = "predictions out-of-fold (tsc, knotlog evaluate settings s1, repeat 1 of 2): "
    rrd = _review_steps(capsys, copied, [(e0, s0), (e1, s1)], says + "1 right, 1 wrong, 0 none")
    cards = [t for e, lines in rrd.texts.items() for _, t in lines if t.startswith("### ")]
    assert len(cards) == 2 and all("| predicted (out-of-fold) | " in c for c in cards)
