"""Review speed: `python -m bench.review [--source FILE] [--repeats R]`.

Records one default episode (`knotlog record --episodes 1 --seed 0`, default settings)
into a temporary folder, or takes `--source`. Then, in the same run, alternating
`--repeats` times: decoding every message of the file with the plain mcap reader and
protobuf (`mcap_protobuf`'s decoder; the baseline), and writing its review recording
(`.rrd`: reading the file, logging to a rerun recording stream saved to disk, flushed and
closed), in this process. Then `knotlog review FILE --save OUT` as a user runs it, in a new
process (Python start-up and imports included). Reports the median seconds of each
(target: the .rrd in <= 2 s), the ratio review / decode, and the file and .rrd sizes.
Writes bench/results/review.json (`bench.results`; `--results DIR` writes there instead).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

from rich.console import Console

from bench import results
from bench.results import at_most, row
from bench.table import figures

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 2.0


def record_default_episode(out: Path) -> Path:
    subprocess.run(
        [sys.executable, "-m", "knotlog", "record", "--out", str(out), "--episodes", "1"]
        + ["--seed", "0", "--progress", "never"],
        cwd=REPO,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return out / "episode-0.mcap"


def decode_everything(path: Path) -> int:
    """Every message decoded, as the mcap documentation does it."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    messages = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _ in reader.iter_decoded_messages():
            messages += 1
    return messages


def write_review(path: Path, rrd: Path) -> int:
    """What `knotlog review FILE --save RRD` does once its modules are loaded."""
    from knotlog.analysis.review import episode, output, recording
    from knotlog.analysis.review.blueprint import default_blueprint

    ep = episode.load(path)
    with output.delivered(output.Sink("save", rrd)) as sink:
        rec, _ = output.open_recording(
            sink,
            name=f"episode {ep.seed}",
            rec_id=output.recording_id("episode", ep.content_hash),
            blueprint=default_blueprint(),
        )
        recording.log_episode(rec, ep, key=ep.seed, predictions=None)
        output.close(rec, sink)
    return len(ep.steps)


def timed(fn: object, *args: object) -> float:
    assert callable(fn)
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def _quiet(command: list[str]) -> None:
    subprocess.run(command, cwd=REPO, check=True, stdout=subprocess.DEVNULL)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.review", description=__doc__)
    parser.add_argument("--source", type=Path, metavar="FILE", help="an episode file to review")
    parser.add_argument("--repeats", type=int, default=5, metavar="R", help="default: 5")
    parser.add_argument("--child-decode", type=Path, help=argparse.SUPPRESS)
    results.add_option(parser)
    args = parser.parse_args(argv)
    if args.child_decode is not None:
        decode_everything(args.child_decode)
        return 0
    work = Path(tempfile.mkdtemp(prefix="knotlog-bench-review-"))
    try:
        start = time.perf_counter()
        source = args.source or record_default_episode(work / "recorded")
        recorded_s = time.perf_counter() - start if args.source is None else None
        rrd = work / "episode.rrd"
        messages = decode_everything(source)  # warm: imports and the page cache
        steps = write_review(source, rrd)
        decode, review = [], []
        for _ in range(args.repeats):
            decode.append(timed(decode_everything, source))
            review.append(timed(write_review, source, rrd))
        cli, decode_cli = [], []
        review_command = [sys.executable, "-m", "knotlog", "review", str(source)]
        review_command += ["--save", str(work / "cli.rrd")]
        decode_command = [sys.executable, "-m", "bench.review", "--child-decode", str(source)]
        for _ in range(max(1, args.repeats // 2)):
            decode_cli.append(timed(_quiet, decode_command))
            cli.append(timed(_quiet, review_command))
        size, rrd_size = source.stat().st_size, rrd.stat().st_size
    finally:
        shutil.rmtree(work, ignore_errors=True)
    table = figures(
        f"knotlog review: one default episode ({steps} steps, {messages} messages, "
        f"{size / 1e6:.2f} MB MCAP -> {rrd_size / 1e6:.2f} MB .rrd), median of {args.repeats}",
        value="seconds",
    )
    dec, rev, run, dec_run = median(decode), median(review), median(cli), median(decode_cli)
    table.add_row(
        "decode every message (mcap + protobuf)",
        f"{dec:.3f}",
        "baseline; runs " + ", ".join(f"{t:.3f}" for t in decode),
    )
    table.add_row(
        "write its review .rrd, in process",
        f"{rev:.3f}",
        f"review / decode: {rev / dec:.2f}; runs " + ", ".join(f"{t:.3f}" for t in review),
    )
    table.add_row(
        "decode every message, new process",
        f"{dec_run:.3f}",
        "baseline with Python start-up and imports",
    )
    verdict = "meets" if run <= TARGET_S else "MISSES"
    table.add_row(
        "knotlog review FILE --save OUT, new process",
        f"{run:.3f}",
        f"{verdict} target <= {TARGET_S:.0f} s; review / decode, new processes: "
        f"{run / dec_run:.2f}",
    )
    if recorded_s is not None:
        table.add_row("recording the episode (setup)", f"{recorded_s:.1f}", "not part of review")
    Console(width=120).print(table)
    runs = f"median of {args.repeats}"
    new = f"new process, median of {len(cli)}"
    rows = [
        row("episode: steps", steps, "steps"),
        row("episode: messages", messages, "messages"),
        row("episode file", size / 1e6, "MB"),
        row("its .rrd", rrd_size / 1e6, "MB"),
        row("decode every message (mcap + protobuf)", dec, "s", what=f"baseline, {runs}"),
        row("write its review .rrd, in process", rev, "s", what=runs),
        row("review / decode, in process", rev / dec, "ratio"),
        row("decode every message, new process", dec_run, "s", what=new),
        at_most("knotlog review FILE --save OUT", run, TARGET_S, "s", what=new),
        row("review / decode, new processes", run / dec_run, "ratio"),
    ]
    results.report("review", rows, prog=parser.prog, args=args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
