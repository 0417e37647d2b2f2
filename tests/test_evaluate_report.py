"""What report.md and report.html show a reader: the summary first, numbered captions,
counts and bands explained, why rows repeat across C, provenance, one colour per
feature set, and an HTML page that stands alone and holds the markdown's numbers."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from knotlog_runner import knotlog
from learn_support import add_features, synthetic_index
from PIL import Image

from knotlog.analysis.evaluate import plots, provenance
from knotlog.analysis.evaluate.curves import Curve
from knotlog.analysis.evaluate.paper import hard_margin
from knotlog.analysis.evaluate.prepared import Prepared, svm
from knotlog.analysis.learn.dataset import Block
from knotlog.analysis.learn.solvers import LinearSettings
from knotlog.cli import main

REPEATS = 2


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One evaluation of a small synthetic index (TSC separable, trajectory noisy)."""
    folder = tmp_path_factory.mktemp("report")
    db = folder / "index.duckdb"
    _, y = synthetic_index(db, "vfh", n_steps=48, seed=1)
    add_features(db, "traj", y, noise=3.0)
    add_features(db, "tsc", y, noise=6.0)
    return folder


@pytest.fixture(scope="module")
def out(report: Path) -> Path:
    out = report / "out"
    code = main(
        [
            "evaluate",
            "--db",
            str(report / "index.duckdb"),
            "--out",
            str(out),
            "--features",
            "tsc,vfh,traj",
            "--repeats",
            str(REPEATS),
            "--permutations",
            "1",
            "--progress",
            "never",
            "--workers",
            "1",
        ]
    )
    assert code == 0
    return out


def _json(out: Path) -> dict[str, Any]:
    loaded: dict[str, Any] = json.loads((out / "report.json").read_text())
    return loaded


def _pct(fraction: float) -> str:
    return f"{100 * fraction:.1f}%"


def test_the_report_opens_with_a_five_line_summary_of_its_own_numbers(out: Path) -> None:
    lines = (out / "report.md").read_text().splitlines()
    headings = [line for line in lines if line.startswith("## ")]
    assert headings[0] == "## Summary"
    start = lines.index("## Summary") + 2
    summary = lines[start : lines.index("", start)]
    assert [line.split(":**")[0] for line in summary] == [
        "- **Best feature set",
        "- **Paired test",
        "- **Failure detection",
        "- **Permutation control",
        "- **Data",
    ]
    data = _json(out)
    nested = data["nested"]
    best = min(nested, key=lambda name: nested[name]["error"])
    assert _pct(nested[best]["error"]) in summary[0]
    assert f"{_pct(nested[best]['ci_low'])} to {_pct(nested[best]['ci_high'])}" in summary[0]
    paired = data["paired_tests"][0]
    assert f"p = {paired['p_value']:.3g}" in summary[1]
    for name, detection in data["failure_detection"]["feature_sets"].items():
        every = detection["all"]
        auroc = "-" if every["auroc"] is None else f"{every['auroc']:.2f}"
        said = f"AUROC {auroc} and recall {every['recall_at_precision_80']:.2f} at precision 0.8"
        assert said in summary[2], name
    for name, control in data["permutation_control"].items():
        verdict = "beats" if nested[name]["ci_high"] < control["error"] else "does not beat"
        assert f"{verdict} shuffled labels ({_pct(nested[name]['ci_high'])}" in summary[3]
    assert f"{data['dataset']['n_steps']} steps" in summary[4]


def test_tables_and_figures_are_numbered_in_order_with_captions(out: Path) -> None:
    markdown = (out / "report.md").read_text()
    tables = [int(n) for n in re.findall(r"^\*\*Table (\d+)\.\*\* \S", markdown, re.M)]
    figures = [int(n) for n in re.findall(r"^\*\*Figure (\d+)\.\*\* \S", markdown, re.M)]
    assert tables == list(range(1, len(tables) + 1))
    # confusions, curves, and failure detection's ROC, precision-recall and reliability
    assert figures == list(range(1, len(figures) + 1)) and len(figures) == 8
    # every table has a caption: as many captions as header rows
    assert len(tables) == len(re.findall(r"^\|[^\n]*\n\|---", markdown, re.M))
    assert markdown.count("![Figure ") == len(figures)
    assert "**Table 1.** Error rates" in markdown  # the paper's Table 1 stays Table 1


def test_captions_say_counts_are_summed_over_repeats_and_define_the_bands(out: Path) -> None:
    markdown = (out / "report.md").read_text()
    data = _json(out)
    assert f"summed over the {REPEATS} outer repeats" in markdown
    failures = data["dataset"]["class_counts"]["failure"]
    row = next(line for line in markdown.splitlines() if line.startswith("| failure | 1.00"))
    assert row.endswith(f"| {REPEATS * failures} |")
    assert "| class | precision | recall | predictions |" in markdown
    splits = data["settings"]["curve_splits"]
    assert f"plus or minus one standard deviation of the error over those {splits} splits" in (
        markdown
    )


def test_rows_the_same_at_every_c_are_explained_when_every_fit_has_a_hard_margin(
    out: Path,
) -> None:
    data = _json(out)
    markdown = (out / "report.md").read_text()
    rows = data["paper_protocol"]
    for protocol in ("90-10", "loocv"):
        mine = [r for r in rows if r["protocol"] == protocol]
        explained = mine[0]["hard_margin"]
        assert all(r["hard_margin"] == explained for r in mine)
        for name in explained:
            assert len({r[name] for r in mine}) == 1  # then its errors are the same
    assert "tsc" in rows[0]["hard_margin"] and "traj" not in rows[0]["hard_margin"]
    assert (
        "Trajectory Shape Context: the 90-10% CV rows are the same at every C because on "
        "every split the fit at C = 0.001 leaves every dual coefficient below C"
    ) in markdown


def test_a_hard_margin_is_found_on_separable_steps_and_not_on_overlapping_ones() -> None:
    rng = np.random.default_rng(0)
    y = np.array(["a", "b"] * 20)
    centres = np.where(y == "a", 5.0, -5.0)[:, None]
    separable = centres + rng.normal(size=(40, 3))
    overlapping = rng.normal(size=(40, 3))
    split = (np.arange(36), np.arange(36, 40))
    for X, expected in ((separable, True), (overlapping, False)):
        data = Prepared("x", X, (Block("x", 0, 3),), 3)
        assert hard_margin(svm(10.0, data, LinearSettings()), data, y, split) is expected


def test_the_provenance_block_names_version_lock_command_and_hashes(out: Path) -> None:
    data = _json(out)
    origin = data["provenance"]
    lock = Path(provenance.__file__).resolve().parents[2] / "lock" / "constraints.txt"
    assert origin["lock"]["sha256"] == hashlib.sha256(lock.read_bytes()).hexdigest()
    assert origin["command"][:2] == ["knotlog", "evaluate"] and "--workers" in origin["command"]
    assert origin["dataset_hash"] == data["dataset"]["content_hash"]
    markdown = (out / "report.md").read_text()
    block = markdown[markdown.index("## Provenance") :]
    assert f"| knotlog | {data['software']['knotlog']} |" in block
    assert origin["lock"]["sha256"] in block and origin["settings_hash"] in block
    assert "--workers" not in block.split("| command |")[1].split("\n")[0]
    assert not re.search(r"\d\d:\d\d:\d\d|UTC", markdown)  # no wall-clock time


def test_the_shown_command_leaves_out_only_options_that_change_no_number() -> None:
    command = (
        "knotlog", "evaluate", "--workers", "2", "--ray", "--seed", "3", "--progress=never",
        "--out", "r", "--ray", "10.0.0.1:6379", "--features", "tsc",
    )  # fmt: skip
    shown = provenance.shown_command(command)
    assert shown == ("knotlog", "evaluate", "--seed", "3", "--features", "tsc")


def test_a_lock_the_environment_differs_from_is_said_so(tmp_path: Path) -> None:
    lock = tmp_path / "constraints.txt"
    lock.write_text("# python: 3.11\nnumpy==0.0.1\n")
    read = provenance.read_lock(lock)
    assert read is not None and read.sha256 == hashlib.sha256(lock.read_bytes()).hexdigest()
    assert len(read.differing) == 1 and read.differing[0].endswith("(lock: 0.0.1)")
    assert provenance.read_lock(tmp_path / "absent.txt") is None


def _pixels_near(path: Path, colour: str) -> int:
    rgb = np.asarray(Image.open(path).convert("RGB"), dtype=np.int64)
    target = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
    return int(np.sum(np.abs(rgb - target).sum(axis=2) < 30))


def test_a_feature_set_has_one_colour_in_every_curve_figure(tmp_path: Path) -> None:
    def curve(name: str, method: str) -> Curve:
        return Curve(name, method, [0.1, 0.5, 1.0], [0.5, 0.4, 0.3], [0.0, 0.0, 0.0])

    methods = ("supervised", "self_training", "label_spreading")
    semi = [curve(name, m) for name in ("tsc", "vfh") for m in methods]
    plots.curves(semi, tmp_path / "semi.png", xlabel="x", title="t", max_category=None)
    plots.curves(
        [curve("vfh", "supervised")], tmp_path / "one.png", xlabel="x", title="t", max_category=None
    )
    for figure in ("semi.png", "one.png"):
        assert _pixels_near(tmp_path / figure, plots.colour("vfh")) > 50, figure
    for absent in ("traj", "tsc_max"):  # colours of sets not drawn: not in the figure
        assert _pixels_near(tmp_path / "semi.png", plots.colour(absent)) == 0, absent
    assert _pixels_near(tmp_path / "one.png", plots.colour("tsc")) == 0


class _Page(HTMLParser):
    """The page's tables (rows of cell texts), image sources and any linked address."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self.images: list[str] = []
        self.links: list[str] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = dict(attrs)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(values.get("src") or "")
        self.links += [v for k, v in attrs if k in ("href", "src") and v and "://" in v]

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _markdown_tables(markdown: str) -> list[list[list[str]]]:
    tables: list[list[list[str]]] = []
    previous = ""
    for line in markdown.splitlines():
        if line.startswith("|") and not line.startswith("|---"):
            if not previous.startswith("|"):
                tables.append([])
            cells = re.split(r"(?<!\\)\|", line.strip().strip("|"))
            tables[-1].append([re.sub(r"\*\*|`", "", c).strip().replace("\\|", "|") for c in cells])
        previous = line
    return tables


def test_report_html_stands_alone_and_holds_the_markdowns_tables(out: Path) -> None:
    text = (out / "report.html").read_text()
    page = _Page()
    page.feed(text)
    page.close()
    assert text.startswith("<!DOCTYPE html>") and "<style>" in text
    markdown = (out / "report.md").read_text()
    assert len(page.images) == markdown.count("![Figure ") == 8
    for source, name in zip(
        page.images, re.findall(r"!\[Figure \d+\]\(([^)]+)\)", markdown), strict=True
    ):
        inlined = base64.b64encode((out / name).read_bytes()).decode("ascii")
        assert source == "data:image/png;base64," + inlined
    assert page.links == [] and "http://" not in text and "https://" not in text
    assert page.tables == _markdown_tables(markdown)
    assert "<h2>Summary</h2>" in text and text.count("<ul>") >= 2


def test_report_json_holds_the_command_as_given_and_the_summary_says_what_did_not_run(
    report: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    done = knotlog(
        capsys, "evaluate", "--db", str(report / "index.duckdb"), "--out", str(tmp_path),
        "--features", "traj", "--protocol", "paper", "--progress", "never",
    )  # fmt: skip
    assert done.code == 0, done.err
    origin = _json(tmp_path)["provenance"]
    assert origin["command"] == [
        "knotlog", "evaluate", "--db", str(report / "index.duckdb"), "--out", str(tmp_path),
        "--features", "traj", "--protocol", "paper", "--progress", "never",
    ]  # fmt: skip
    markdown = (tmp_path / "report.md").read_text()
    assert "no nested estimate (--protocol paper)" in markdown
    assert "- **Permutation control:** not run (--protocol paper)." in markdown
