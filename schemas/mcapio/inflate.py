"""A chunk's records, decompressed without trusting any size the file declares.

A chunk says how large its records are (`uncompressed_size`), and a zstd or lz4 frame
may say so again in its header; both are the file's word, so neither may decide an
allocation alone. `Budget` caps what all of a file's chunks may inflate to, at
MAX_INFLATION times the file's size (real episodes inflate 1.5 to 25 times: point
clouds barely compress, rendered images do); `decompress` refuses a frame whose header
disagrees with the chunk before decompressing it, and never makes more than the chunk
declared.
"""

from __future__ import annotations

from dataclasses import dataclass

import lz4.frame  # type: ignore[import-untyped]
import zstandard

from knotlog.schemas.mcapio.damage import DamagedFileError

MAX_INFLATION = 100  # a file's chunks may decompress to at most this many times its size


@dataclass
class Budget:
    """What a file's chunks may still decompress to, in bytes."""

    left: int

    @staticmethod
    def of(file_size: int) -> Budget:
        return Budget(MAX_INFLATION * file_size)

    def spend(self, size: int, where: str) -> None:
        if size > self.left:
            raise DamagedFileError(
                "corrupt",
                f"{where} declares {size} bytes of records: with the chunks before it, more "
                f"than {MAX_INFLATION} times the file's size (a decompression bomb?)",
            )
        self.left -= size


def decompress(
    compression: str,
    raw: memoryview,
    size: int,
    *,
    where: str,
    decompressor: zstandard.ZstdDecompressor,
) -> bytes:
    """The `size` bytes of records that `raw` holds compressed, or `DamagedFileError`."""
    try:
        if compression == "zstd":
            declared = zstandard.frame_content_size(raw)  # -1: not in the frame header
            if declared not in (-1, size):
                raise DamagedFileError(
                    "corrupt", f"{where} holds a zstd frame of {declared} bytes, not {size}"
                )
            records: bytes = decompressor.decompress(raw, max_output_size=size)
        elif compression == "lz4":
            frame = lz4.frame.LZ4FrameDecompressor()
            records = frame.decompress(raw, max_length=size)  # not the size in its header
            if not frame.eof:
                if len(records) < size:
                    raise DamagedFileError("corrupt", f"{where} does not decompress (cut short)")
                raise DamagedFileError("corrupt", f"{where} holds more than {size} bytes")
        elif compression == "":
            if len(raw) != size:
                raise DamagedFileError("corrupt", f"{where} has the wrong size")
            records = bytes(raw)
        else:
            raise DamagedFileError("corrupt", f"unknown chunk compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError) as e:  # lz4 raises RuntimeError
        raise DamagedFileError("corrupt", f"{where} does not decompress ({e})") from e
    if len(records) != size:
        raise DamagedFileError("corrupt", f"{where} has the wrong size")
    return records
