"""The model file: one `.npz` (a zip of deflated `.npy` arrays), no pickle anywhere.

Members (all little-endian, C order):

- `header`, uint8 (n,): UTF-8 JSON: format, format version, feature kind, transformer
  params and their hash, classes, blocks, C and how it was chosen, calibration, training
  set, software versions;
- `scale`, float64 (n_features,): `BlockScaler.scale_`, x is multiplied by it first;
- `coef`, float64 (n_pairs, n_features): one-vs-one weights on scaled features, in
  LIBSVM's orientation (see `knotlog.analysis.model.ovo`);
- `intercept`, float64 (n_pairs,): one-vs-one intercepts;
- `platt`, float64 (n_pairs, 2): each pair's sigmoid (A, B) for the confidence.

Loading reads the file once (refused unread above `archive.MAX_MODEL_BYTES`), checks the
zip's directory and every member's flags, method and declared sizes against the file's
size and the caps (`knotlog.analysis.model.archive`) and that the zip holds exactly these members,
reads each member's `.npy` header (dtype and shape) before any data and refuses object
dtypes and shapes the member cannot hold, checks the header JSON (its fields, and the
sizes they imply against the same cap) before any array is inflated, then loads with
`np.load(..., allow_pickle=False)` and validates every array's shape against the header
and the transformer parameters against their ranges (`knotlog.analysis.features.constraints`).
Anything wrong, including any zip, deflate or JSON failure, is one `ModelFileError` line
naming the file. Writing is atomic (a temporary file in the same folder, fsync, rename)
and deterministic (fixed zip timestamps), so the same model gives the same bytes and the
same hash; a failed write is one line and leaves no temporary.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import math
import os
import re
import struct
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from knotlog.analysis import feature_kinds
from knotlog.analysis.model.archive import (
    MAX_MODEL_BYTES,
    check_directory,
    check_members,
    read_model_bytes,
)
from knotlog.analysis.model.errors import ModelFileError
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened

FORMAT = "knotlog-model"
FORMAT_VERSION = 1
SUFFIX = ".knotlog-model"
MAX_HEADER_BYTES = 1 << 20
MAX_VALUES = MAX_MODEL_BYTES // 8  # float64 values a model's arrays may hold in all
MEMBERS = ("header", "scale", "coef", "intercept", "platt")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_HEX64 = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class ModelBlock:
    name: str
    start: int
    stop: int


@dataclass(frozen=True)
class Model:
    kind: str
    params: dict[str, Any]  # the transformer's get_params(), as in the features table
    params_hash: str
    classes: tuple[str, ...]  # sorted, as scikit-learn's classes_
    blocks: tuple[ModelBlock, ...]
    C: float
    scale: NDArray[np.float64]  # (n_features,)
    coef: NDArray[np.float64]  # (n_pairs, n_features)
    intercept: NDArray[np.float64]  # (n_pairs,)
    platt: NDArray[np.float64]  # (n_pairs, 2)
    selection: dict[str, Any]  # how C was chosen
    calibration: dict[str, Any]
    training: dict[str, Any]
    versions: dict[str, str]
    sha256: str = field(default="", compare=False)  # of the file it was loaded from

    @property
    def n_features(self) -> int:
        return int(self.scale.shape[0])

    @property
    def n_pairs(self) -> int:
        return len(self.classes) * (len(self.classes) - 1) // 2

    def header(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "kind": self.kind,
            "params": self.params,
            "params_hash": self.params_hash,
            "n_features": self.n_features,
            "classes": list(self.classes),
            "blocks": [{"name": b.name, "start": b.start, "stop": b.stop} for b in self.blocks],
            "C": self.C,
            "selection": self.selection,
            "calibration": self.calibration,
            "training": self.training,
            "versions": self.versions,
        }


# -- writing ------------------------------------------------------------------------------


def _member(archive: zipfile.ZipFile, name: str, array: NDArray[Any]) -> None:
    info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
    info.compress_type = zipfile.ZIP_DEFLATED
    with archive.open(info, "w", force_zip64=True) as out:
        np.lib.format.write_array(out, np.ascontiguousarray(array), allow_pickle=False)


def to_bytes(model: Model) -> bytes:
    header = json.dumps(model.header(), sort_keys=True, separators=(",", ":")).encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        _member(archive, "header", np.frombuffer(header, np.uint8))
        _member(archive, "scale", np.asarray(model.scale, "<f8"))
        _member(archive, "coef", np.asarray(model.coef, "<f8"))
        _member(archive, "intercept", np.asarray(model.intercept, "<f8"))
        _member(archive, "platt", np.asarray(model.platt, "<f8"))
    return buffer.getvalue()


def save(model: Model, path: Path) -> str:
    """Write the model to `path` atomically (a temporary file in the same folder, fsync,
    rename, fsync of the folder); its SHA-256. A failed write leaves no temporary and is
    one `KnotlogError` line."""
    data = to_bytes(model)
    validate(model)  # never write what `load` would refuse
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise KnotlogError(f"{path}: cannot write the model file: {e.strerror or e}") from e
    umask = os.umask(0)
    os.umask(umask)
    try:
        with os.fdopen(fd, "wb") as out:
            os.fchmod(out.fileno(), 0o666 & ~umask)  # as an ordinary new file, not 0600
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, path)
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)  # the rename itself survives a crash
        finally:
            os.close(folder)
    except BaseException as e:
        Path(temp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise KnotlogError(f"{path}: cannot write the model file: {e.strerror or e}") from e
        raise
    return hashlib.sha256(data).hexdigest()


# -- reading ------------------------------------------------------------------------------


def _npy_header(member: IO[bytes]) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    version = np.lib.format.read_magic(member)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(member)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(member)
    raise ValueError(f"unsupported .npy version {version[0]}.{version[1]}")


def _expected(header: dict[str, Any]) -> dict[str, tuple[str, tuple[int, ...]]]:
    d, k = int(header["n_features"]), len(header["classes"])
    n_pairs = k * (k - 1) // 2
    return {
        "scale": ("<f8", (d,)),
        "coef": ("<f8", (n_pairs, d)),
        "intercept": ("<f8", (n_pairs,)),
        "platt": ("<f8", (n_pairs, 2)),
    }


def load(path: Path) -> Model:
    """The model in `path`; a one-line `ModelFileError` for anything else."""
    return from_bytes(read_model_bytes(path), path)


def from_bytes(data: bytes, path: Path | str = "<model>") -> Model:
    if not data.startswith(b"PK\x03\x04"):
        raise ModelFileError(path, f"not a knotlog model file (expected a {SUFFIX} file)")
    check_directory(data, path)
    try:
        header, arrays = _read(data, path)
    except ModelFileError:
        raise
    except zipfile.BadZipFile as e:
        raise ModelFileError(path, f"damaged model file (cut short or corrupt: {e})") from e
    # What zipfile, zlib, numpy's .npy reader and json raise on bytes they cannot read
    # (RuntimeError covers an encrypted member, NotImplementedError a method, and
    # RecursionError deep nesting: each is checked for first, this is the backstop).
    except (
        OSError,
        ValueError,
        EOFError,
        KeyError,
        IndexError,
        zlib.error,
        struct.error,
        RuntimeError,
        OverflowError,
        zipfile.LargeZipFile,
    ) as e:
        why = flattened(e) or type(e).__name__
        raise ModelFileError(path, f"damaged model file ({why})") from e
    model = _model(header, arrays, path)
    model = replace(model, sha256=hashlib.sha256(data).hexdigest())
    validate(model, path)
    return model


def _read(data: bytes, path: Path | str) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        names = sorted(archive.namelist())
        want = sorted(f"{m}.npy" for m in MEMBERS)
        if names != want:
            raise ModelFileError(
                path,
                f"not a knotlog model file (members {', '.join(names) or 'none'}, "
                f"expected {', '.join(want)})",
            )
        check_members(archive, len(data), path)
        declared = {}
        for name in MEMBERS:
            with archive.open(f"{name}.npy") as member:
                shape, fortran, dtype = _npy_header(member)
            if dtype.hasobject:
                raise ModelFileError(
                    path, f"member {name} holds Python objects (a pickle); refused"
                )
            if math.prod(shape) * dtype.itemsize > archive.getinfo(f"{name}.npy").file_size:
                raise ModelFileError(
                    path, f"damaged model file (member {name} is too small for {shape})"
                )
            declared[name] = (dtype.str, tuple(shape), fortran)
    kind, shape, fortran = declared["header"]
    if kind != "|u1" or len(shape) != 1 or fortran or shape[0] > MAX_HEADER_BYTES:
        raise ModelFileError(path, f"damaged model file (header is {kind} {shape})")
    archive_arrays = np.load(io.BytesIO(data), allow_pickle=False)
    with archive_arrays:
        raw = bytes(archive_arrays["header"])
        try:
            header = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ModelFileError(path, f"damaged model file (header is not JSON: {e})") from e
        except RecursionError as e:
            raise ModelFileError(
                path, "damaged model file (header is not JSON: nested too deeply)"
            ) from e
        _check_header(header, path)
        for name, (want_dtype, want_shape) in _expected(header).items():
            got = declared[name]
            if got[0] != want_dtype or got[1] != want_shape or got[2]:
                raise ModelFileError(
                    path,
                    f"damaged model file ({name} is {got[0]} {got[1]}, "
                    f"expected {want_dtype} {want_shape})",
                )
        arrays = {name: archive_arrays[name] for name in MEMBERS if name != "header"}
    return header, arrays


def _fail(path: Path | str, why: str) -> ModelFileError:
    return ModelFileError(path, f"invalid model file: {why}")


def _typed(
    header: dict[str, Any], key: str, kind: type | tuple[type, ...], path: Path | str
) -> Any:
    if key not in header:
        raise _fail(path, f"header has no {key!r}")
    value = header[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float)):
        raise _fail(path, f"header field {key!r} is {type(value).__name__}")
    return value


def _check_header(header: Any, path: Path | str) -> None:
    """Every header field present, of its type and in range, checked in the header's order
    (the first one wrong is the one the message names)."""
    _check_format(header, path)
    kind = _typed(header, "kind", str, path)
    if kind not in feature_kinds.KINDS:
        raise _fail(path, f"unknown feature kind {kind!r}")
    _typed(header, "params", dict, path)
    if not _HEX64.fullmatch(_typed(header, "params_hash", str, path)):
        raise _fail(path, "params_hash is not a SHA-256")
    _check_size(header, path)
    _check_blocks(_typed(header, "blocks", list, path), path)
    C = _typed(header, "C", (int, float), path)
    if not math.isfinite(C) or C <= 0:
        raise _fail(path, f"C is {C!r}")
    for key in ("selection", "calibration", "training", "versions"):
        _typed(header, key, dict, path)
    if not all(isinstance(v, str) for v in header["versions"].values()):
        raise _fail(path, "versions are not all text")


def _check_format(header: Any, path: Path | str) -> None:
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(path, "not a knotlog model file (no knotlog-model header)")
    version = header.get("format_version")
    if version != FORMAT_VERSION:
        raise ModelFileError(
            path,
            f"model format version {version!r}; this knotlog reads version {FORMAT_VERSION} "
            "(train the model again with `knotlog train`)",
        )


def _check_size(header: dict[str, Any], path: Path | str) -> None:
    """The features and classes, and the values they make within MAX_VALUES."""
    d = _typed(header, "n_features", int, path)
    classes = _typed(header, "classes", list, path)
    if not all(isinstance(c, str) for c in classes):
        raise _fail(path, "classes are not all text")
    if len(classes) < 2 or sorted(set(classes)) != classes:
        raise _fail(path, "classes must be at least two distinct labels, sorted")
    n_pairs = len(classes) * (len(classes) - 1) // 2
    n_values = d + n_pairs * d + 3 * n_pairs  # scale, coef, intercept, platt
    if d <= 0 or n_values > MAX_VALUES:
        raise _fail(
            path,
            f"{d} features for {len(classes)} classes make {n_values:,} values, "
            f"more than the {MAX_VALUES:,} a model may hold",
        )


def _check_blocks(blocks: list[Any], path: Path | str) -> None:
    for b in blocks:
        if not isinstance(b, dict) or set(b) != {"name", "start", "stop"}:
            raise _fail(path, "a block is not {name, start, stop}")
        if not isinstance(b["name"], str) or not all(
            isinstance(b[k], int) and not isinstance(b[k], bool) for k in ("start", "stop")
        ):
            raise _fail(path, "a block's fields have the wrong types")


def _model(header: dict[str, Any], arrays: dict[str, NDArray[Any]], path: Path | str) -> Model:
    return Model(
        kind=header["kind"],
        params=header["params"],
        params_hash=header["params_hash"],
        classes=tuple(header["classes"]),
        blocks=tuple(ModelBlock(b["name"], b["start"], b["stop"]) for b in header["blocks"]),
        C=float(header["C"]),
        scale=np.asarray(arrays["scale"], np.float64),
        coef=np.asarray(arrays["coef"], np.float64),
        intercept=np.asarray(arrays["intercept"], np.float64),
        platt=np.asarray(arrays["platt"], np.float64),
        selection=header["selection"],
        calibration=header["calibration"],
        training=header["training"],
        versions=header["versions"],
    )


def _check_params(kind: str, params: dict[str, Any], path: Path | str) -> None:
    """The transformer parameters within their ranges and memory limit, before any
    transformer is built from them (which `knotlog.analysis.model.episode.transformer` does)."""
    try:
        feature_kinds.make_estimator(kind, params)  # imports the feature code: heavy
    except (ValueError, TypeError) as e:
        raise _fail(path, f"{kind} parameters: {flattened(e)}") from e


def validate(model: Model, path: Path | str = "<model>") -> None:
    """Consistency of a model's fields with each other (shapes, tiling, finiteness), and
    its transformer parameters within their ranges."""
    d, n_pairs = model.n_features, model.n_pairs
    shapes = {
        "scale": (model.scale.shape, (d,)),
        "coef": (model.coef.shape, (n_pairs, d)),
        "intercept": (model.intercept.shape, (n_pairs,)),
        "platt": (model.platt.shape, (n_pairs, 2)),
    }
    for name, (got, want) in shapes.items():
        if got != want:
            raise _fail(path, f"{name} has shape {got}, expected {want}")
    if model.kind not in feature_kinds.KINDS:
        raise _fail(path, f"unknown feature kind {model.kind!r}")
    if feature_kinds.params_hash(model.kind, model.params) != model.params_hash:
        raise _fail(path, "params_hash does not match the params")
    _check_params(model.kind, model.params, path)
    ranges = sorted((b.start, b.stop) for b in model.blocks)
    if (
        not ranges
        or ranges[0][0] != 0
        or ranges[-1][1] != d
        or any(a[1] != b[0] or a[0] >= a[1] for a, b in itertools.pairwise(ranges))
        or ranges[-1][0] >= ranges[-1][1]
    ):
        raise _fail(path, f"blocks do not tile the {d} features")
    for name in ("scale", "coef", "intercept", "platt"):
        if not np.all(np.isfinite(getattr(model, name))):
            raise _fail(path, f"{name} holds values that are not finite")
    if not np.all(model.scale > 0):
        raise _fail(path, "scale holds values that are not positive")
