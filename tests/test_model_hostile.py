"""Hostile model files and bad `knotlog train` outputs (issue 20): every tampered file is
made from a real trained model file and refused in one line naming it, before anything
large is inflated or allocated; the transformer parameters a model file carries are
bounded; `train --out` to a folder or a full disk is one line and leaves no temporary; C
and the seeds, repeats, permutations and workers of train and evaluate are bounded.
Probes that allocated gigabytes before run in a process whose memory is capped."""

from __future__ import annotations

import io
import json
import os
import re
import struct
import tracemalloc
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from disk_support import tmpfs
from knotlog_runner import MEMORY_CAP, knotlog, run_knotlog
from learn_support import trained_model

from knotlog.analysis import feature_kinds
from knotlog.analysis.features import TrajectoryShapeContext
from knotlog.analysis.model import ModelFileError, modelfile
from knotlog.analysis.model.train import Trained
from knotlog.cli import build_parser
from knotlog.core.errors import KnotlogError

Tamper = Callable[[bytes], bytes]


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Trained, Path]:
    return trained_model(tmp_path_factory.mktemp("hostile"))


def _directory(data: bytes) -> Iterator[tuple[int, str]]:
    """(offset, name) of each central directory entry."""
    end = data.rfind(b"PK\x05\x06")
    count, _, offset = struct.unpack_from("<HII", data, end + 10)
    for _ in range(count):
        name_length, extra, comment = struct.unpack_from("<HHH", data, offset + 28)
        yield offset, data[offset + 46 : offset + 46 + name_length].decode()
        offset += 46 + name_length + extra + comment


def patched(
    data: bytes, member: str, *, flags: int = -1, method: int = -1, size: int = -1
) -> bytes:
    """`data` with a member's flags or compression method changed in its local header and
    its directory entry, or its declared inflated size in its directory entry."""
    out = bytearray(data)
    local = zipfile.ZipFile(io.BytesIO(data)).getinfo(member).header_offset
    (entry,) = [offset for offset, name in _directory(data) if name == member]
    for value, at in ((flags, (local + 6, entry + 8)), (method, (local + 8, entry + 10))):
        if value >= 0:
            for offset in at:
                struct.pack_into("<H", out, offset, value)
    if size >= 0:
        struct.pack_into("<I", out, entry + 24, size)
    return bytes(out)


def rebuilt(data: bytes, **replaced: bytes) -> bytes:
    """The model file's members written again, some of them replaced by raw `.npy` bytes."""
    source = zipfile.ZipFile(io.BytesIO(data))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for info in source.infolist():
            stem = info.filename.removesuffix(".npy")
            archive.writestr(info.filename, replaced.get(stem, source.read(info.filename)))
    return buffer.getvalue()


def npy(array: np.ndarray[Any, Any]) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array(out, array, allow_pickle=False)
    return out.getvalue()


def deep_json(data: bytes) -> bytes:
    nested = ("[" * 200_000 + "]" * 200_000).encode()
    return rebuilt(data, header=npy(np.frombuffer(nested, np.uint8)))


def bad_crc(data: bytes) -> bytes:
    out = bytearray(data)
    (entry,) = [offset for offset, name in _directory(data) if name == "header.npy"]
    out[entry + 16] ^= 0xFF
    return bytes(out)


def big_directory(data: bytes) -> bytes:
    buffer = io.BytesIO(data)
    with zipfile.ZipFile(buffer, "a") as archive:
        for i in range(3000):
            archive.writestr(f"padding-{i:05}", b"")
    return buffer.getvalue()


def zip64_locator(data: bytes) -> bytes:
    end = data.rfind(b"PK\x05\x06")
    return data[:end] + b"PK\x06\x07" + bytes(16) + data[end:]


@pytest.mark.parametrize(
    ("tamper", "why"),
    [
        (lambda d: patched(d, "coef.npy", flags=0x1), "member coef.npy is encrypted"),
        (lambda d: patched(d, "coef.npy", method=99), "uses compression method 99"),
        (lambda d: patched(d, "coef.npy", method=12), "uses compression method 12"),
        (lambda d: patched(d, "coef.npy", size=0xFFFFFFF0), "declares 4,294,967,280 bytes from"),
        (deep_json, "header is not JSON: nested too deeply"),
        (bad_crc, "Bad CRC-32 for file 'header.npy'"),
        (big_directory, "a central directory of"),
        (zip64_locator, "a zip64 directory"),
    ],
    ids=["encrypted", "method-99", "bzip2", "size-lie", "deep-json", "crc", "directory", "zip64"],
)
def test_a_tampered_model_file_is_one_line_naming_it(
    capsys: pytest.CaptureFixture[str],
    trained: tuple[Path, Trained, Path],
    tmp_path: Path,
    tamper: Tamper,
    why: str,
) -> None:
    path = tmp_path / "tampered.knotlog-model"
    path.write_bytes(tamper(trained[2].read_bytes()))
    with pytest.raises(ModelFileError, match=why):
        modelfile.load(path)
    run = knotlog(capsys, "predict", str(path), "--db", str(trained[0]))
    assert run.code == 1 and run.err.startswith(f"knotlog: {path}: ") and why in run.err
    assert run.err.count("\n") == 1 and run.out == ""


def declaring(data: bytes, n_features: int) -> bytes:
    """A model file of `data`'s header declaring `n_features` features for two classes,
    with arrays of zeros that really inflate to that (deflate packs them 1000 to 1)."""
    header = json.loads(bytes(np.load(io.BytesIO(data))["header"]).decode())
    header.update(
        n_features=n_features,
        classes=["a", "b"],
        blocks=[{"name": "all", "start": 0, "stop": n_features}],
    )
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, shape in (("scale", (n_features,)), ("coef", (1, n_features))):
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                dims = {"descr": "<f8", "fortran_order": False, "shape": shape}
                np.lib.format.write_array_header_2_0(member, dims)
                zeros = bytes(1 << 20)
                for _ in range(n_features * 8 >> 20):
                    member.write(zeros)
        small = {"intercept": np.zeros(1), "platt": np.zeros((1, 2))}
        text = json.dumps(header).encode()
        for name, array in {"header": np.frombuffer(text, np.uint8), **small}.items():
            archive.writestr(f"{name}.npy", npy(array))
    return buffer.getvalue()


def test_a_small_file_declaring_2_to_the_25_features_is_refused_before_inflating(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    path = tmp_path / "huge.knotlog-model"
    path.write_bytes(declaring(trained[2].read_bytes(), 1 << 25))
    assert path.stat().st_size < 1 << 20  # 537 MB of arrays in half a megabyte
    tracemalloc.start()
    try:
        with pytest.raises(ModelFileError) as error:
            modelfile.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert re.fullmatch(
        rf"{path}: the members declare 536,87\d,\d{{3}} bytes inflated, more than a model "
        r"file may hold \(268,435,456 bytes\)",
        str(error.value),
    ), error.value
    assert peak < 8 << 20, peak
    done = run_knotlog("predict", str(path), str(tmp_path / "e.mcap"), memory_cap=MEMORY_CAP)
    assert done.returncode == 1 and done.stderr == f"knotlog: {error.value}\n"


def test_a_file_larger_than_any_model_or_not_a_file_is_refused_unread(tmp_path: Path) -> None:
    sparse = tmp_path / "sparse.knotlog-model"
    with sparse.open("wb") as f:
        f.truncate(300 << 20)  # takes no disk, would take 300 MB of memory
    with pytest.raises(ModelFileError, match="314,572,800 bytes, more than a model file may be"):
        modelfile.load(sparse)
    # /dev/zero was read until memory ran out, a FIFO without a writer waited for ever.
    fifo = tmp_path / "fifo.knotlog-model"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo)):
        episode = str(tmp_path / "e.mcap")
        done = run_knotlog("predict", path, episode, memory_cap=MEMORY_CAP, timeout=60)
        assert done.returncode == 1 and done.stderr == (
            f"knotlog: {path}: not a regular file, so not a model file\n"
        )


@pytest.fixture(scope="module")
def huge_parameters(
    trained: tuple[Path, Trained, Path], tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """The trained model made a TSC model whose `params.T` is 1e9, its parameter hash
    recomputed so that the hash check passes."""
    model = modelfile.load(trained[2])
    params = {**TrajectoryShapeContext().get_params(), "T": 10**9, "grippers": ["left", "right"]}
    odd = replace(
        model, kind="tsc", params=params, params_hash=feature_kinds.params_hash("tsc", params)
    )
    path = tmp_path_factory.mktemp("huge-parameters") / "huge-T.knotlog-model"
    path.write_bytes(modelfile.to_bytes(odd))  # `save` would refuse it
    return path


def test_a_model_whose_t_is_a_billion_is_one_line_in_predict_under_a_memory_cap(
    huge_parameters: Path, tmp_path: Path
) -> None:
    done = run_knotlog(
        "predict", str(huge_parameters), str(tmp_path / "e.mcap"), memory_cap=MEMORY_CAP
    )
    assert done.returncode == 1 and done.stderr == (
        f"knotlog: {huge_parameters}: invalid model file: tsc parameters: "
        "T must be an integer in [1, 1000], got 1000000000\n"
    )


def test_a_model_whose_t_is_a_billion_is_one_line_in_review_under_a_memory_cap(
    huge_parameters: Path, recorded_one_worker: Path, tmp_path: Path
) -> None:
    episode = sorted(recorded_one_worker.glob("episode-*.mcap"))[0]
    rrd = tmp_path / "review.rrd"
    done = run_knotlog(
        "review",
        str(episode),
        "--model",
        str(huge_parameters),
        "--save",
        str(rrd),
        memory_cap=MEMORY_CAP,
    )
    assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"knotlog: {huge_parameters}: invalid model file: tsc")
    assert not rrd.exists()


# -- train's output and options -----------------------------------------------------------


def test_train_out_a_folder_is_one_line_before_training(
    capsys: pytest.CaptureFixture[str], trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    db = str(trained[0])
    run = knotlog(capsys, "train", "--db", db, "--features", "vfh", "--out", str(tmp_path))
    assert run.code == 1 and run.err == (
        f"knotlog: --out {tmp_path}: is a folder; give the model file's name\n"
    )
    assert os.listdir(tmp_path) == [] and run.out == ""


def test_saving_onto_a_folder_is_one_line_and_leaves_no_temporary(
    trained: tuple[Path, Trained, Path], tmp_path: Path
) -> None:
    (tmp_path / "model").mkdir()
    with pytest.raises(KnotlogError, match="cannot write the model file: Is a directory"):
        modelfile.save(trained[1].model, tmp_path / "model")
    assert os.listdir(tmp_path) == ["model"] and os.listdir(tmp_path / "model") == []


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs filled to the last byte; skipped unless root may mount one."""
    with tmpfs(tmp_path / "full", size="64k") as mount:
        with (mount / "filler").open("wb", buffering=0) as f:
            try:
                while True:
                    f.write(bytes(4096))
            except OSError:
                pass
        yield mount


def test_train_on_a_full_disk_is_one_line_and_leaves_no_temporary(
    capsys: pytest.CaptureFixture[str], trained: tuple[Path, Trained, Path], full_disk: Path
) -> None:
    out = full_disk / "model.knotlog-model"
    db = str(trained[0])
    run = knotlog(capsys, "train", "--db", db, "--features", "vfh", "--C", "0.1", "--out", str(out))
    assert run.code == 1 and run.err == (
        f"knotlog: {out}: cannot write the model file: No space left on device\n"
    )
    assert os.listdir(full_disk) == ["filler"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("train", "--C", "1e308"), "auto or a number in [1e-07, 1000]"),
        (("train", "--C", "1e4"), "auto or a number in [1e-07, 1000]"),
        (("train", "--C", "1e-8"), "auto or a number in [1e-07, 1000]"),
        (("train", "--C", "nan"), "auto or a number in [1e-07, 1000]"),
        (("train", "--seed", "4294967296"), "an integer in [0, 4294967295]"),
        (("evaluate", "--seed", "4294967296"), "an integer in [0, 4294967295]"),
        (("evaluate", "--repeats", "101"), "an integer in [1, 100]"),
        (("evaluate", "--permutations", "101"), "an integer in [1, 100]"),
        (("evaluate", "--workers", "257"), "an integer in [1, 256]"),
    ],
)
def test_train_and_evaluate_options_out_of_range_are_usage_errors(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: tuple[str, str, str], expected: str
) -> None:
    _, option, value = args
    run = knotlog(capsys, *args, "--db", str(tmp_path / "index.duckdb"))
    assert run.code == 2 and run.out == ""
    assert run.err == f"knotlog: error: argument {option}: expected {expected}, got {value!r}\n"


def test_the_ends_of_the_ranges_are_accepted() -> None:
    parser = build_parser()
    assert parser.parse_args(["train", "--C", "1e-7", "--seed", "4294967295"]).C == 1e-7
    assert parser.parse_args(["train", "--C", "1000"]).C == 1000.0
    assert parser.parse_args(["train", "--C", "auto"]).C is None
    options = parser.parse_args(["evaluate", "--repeats", "100", "--workers", "256"])
    assert (options.repeats, options.workers, options.permutations) == (100, 256, 2)
