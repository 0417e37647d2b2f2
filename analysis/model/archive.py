"""The zip container of a model file, checked before any member is inflated.

A model file is small on disk and its arrays are deflated, so what a file declares is
checked against the file's own size and against fixed caps first: the file's size
(`MAX_MODEL_BYTES`), the central directory's (`MAX_DIRECTORY_BYTES`, read from the end
record before `zipfile` parses the directory), and for each member: no encryption, the
stored or deflate method only, compressed bytes that lie within the file, an inflated size
deflate can give from them (`MAX_DEFLATE_RATIO`), and inflated sizes that sum to at most
`MAX_MODEL_BYTES`. Each refusal is one `ModelFileError` line naming the file.
"""

from __future__ import annotations

import os
import stat
import struct
import zipfile
from pathlib import Path

from knotlog.analysis.model.errors import ModelFileError

# The most a model file may be on disk and may inflate to: a 7-class TSC model with the
# default parameters inflates to about 7 MB (0.6 MB on disk).
MAX_MODEL_BYTES = 256 << 20
MAX_DIRECTORY_BYTES = 64 << 10  # five entries take about 300 bytes
MAX_DEFLATE_RATIO = 1032  # deflate's limit: at best 258 bytes from each 2-bit code
_END = struct.Struct("<4s4H2LH")  # end of central directory record
_ZIP64_LOCATOR = b"PK\x06\x07"


def read_model_bytes(path: Path) -> bytes:
    """The bytes of the file at `path`, refused unread when it is not a regular file (a
    FIFO blocks, a device reads without end) or is larger than a model file may be."""
    try:
        kind = path.stat().st_mode
        if stat.S_ISDIR(kind):
            raise ModelFileError(path, "is a folder, not a model file")
        if not stat.S_ISREG(kind):
            raise ModelFileError(path, "not a regular file, so not a model file")
        with path.open("rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_MODEL_BYTES:
                raise ModelFileError(
                    path,
                    f"{size:,} bytes, more than a model file may be ({MAX_MODEL_BYTES:,} bytes)",
                )
            data = f.read(size + 1)  # read(n) allocates n bytes first
    except FileNotFoundError:
        raise ModelFileError(path, "no such model file") from None
    except OSError as e:
        raise ModelFileError(path, f"cannot read: {e.strerror or e}") from e
    if len(data) > size:
        raise ModelFileError(path, "the file grew while it was read")
    return data


def check_directory(data: bytes, path: Path | str) -> None:
    """The end record's central directory size, before `zipfile` parses (and holds an
    object per entry of) the directory; found as `zipfile` finds it."""
    end = len(data) - _END.size
    if not (end >= 0 and data[end : end + 4] == b"PK\x05\x06" and data[-2:] == b"\0\0"):
        end = data.rfind(b"PK\x05\x06", max(0, len(data) - _END.size - 0xFFFF))
    if end < 0 or end + _END.size > len(data):
        return  # no end record: `zipfile` says so
    if data[max(0, end - 20) : end - 16] == _ZIP64_LOCATOR:
        raise ModelFileError(path, "damaged model file (a zip64 directory; model files have none)")
    directory_size = _END.unpack_from(data, end)[5]
    if directory_size > MAX_DIRECTORY_BYTES:
        raise ModelFileError(
            path,
            f"damaged model file (a central directory of {directory_size:,} bytes; "
            f"a model file's is at most {MAX_DIRECTORY_BYTES:,})",
        )


def check_members(archive: zipfile.ZipFile, file_size: int, path: Path | str) -> None:
    """Each member's flags, method and sizes against the file's size and the caps."""
    total = 0
    for info in archive.infolist():
        name = info.filename
        if info.flag_bits & 0x1:
            raise ModelFileError(path, f"member {name} is encrypted; model files are not")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise ModelFileError(
                path,
                f"member {name} uses compression method {info.compress_type}; "
                "model files are deflated",
            )
        packed, size = info.compress_size, info.file_size
        bound = packed if info.compress_type == zipfile.ZIP_STORED else packed * MAX_DEFLATE_RATIO
        if info.header_offset + packed > file_size or size > bound:
            raise ModelFileError(
                path,
                f"damaged model file (member {name} declares {size:,} bytes from {packed:,} "
                f"compressed, in a file of {file_size:,})",
            )
        total += size
    if total > MAX_MODEL_BYTES:
        raise ModelFileError(
            path,
            f"the members declare {total:,} bytes inflated, more than a model file may hold "
            f"({MAX_MODEL_BYTES:,} bytes)",
        )
