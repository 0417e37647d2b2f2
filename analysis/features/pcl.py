"""Running PCL's reference tools (Debian `pcl-tools`) on a cloud: ASCII PCD in, PCD out.

Used by the tests and the benchmark to compare `vfh` with `pcl_vfh_estimation`.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

VFH_TOOL = "pcl_vfh_estimation"
_COMPUTED = re.compile(r"\[done, ([0-9.]+) ms : 1 points\]")


@dataclass(frozen=True)
class PclVfhRun:
    values: NDArray[np.float32]  # the 308 bins
    wall_s: float  # the tool's whole process: start, read the PCD, compute, write
    compute_ms: float | None  # what the tool reports for the computation alone


def vfh_tool() -> str | None:
    """The path of `pcl_vfh_estimation`, or None when it is not installed."""
    return shutil.which(VFH_TOOL)


def write_ascii_pcd(path: Path, points: ArrayLike, normals: ArrayLike) -> None:
    """An ASCII PCD with fields x y z normal_x normal_y normal_z (float32, exact digits)."""
    data = np.hstack([np.asarray(points, np.float32), np.asarray(normals, np.float32)])
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        "FIELDS x y z normal_x normal_y normal_z\nSIZE 4 4 4 4 4 4\nTYPE F F F F F F\n"
        f"COUNT 1 1 1 1 1 1\nWIDTH {len(data)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {len(data)}\nDATA ascii\n"
    )
    with path.open("w") as f:
        f.write(header)
        np.savetxt(f, data, fmt="%.9g")  # 9 significant digits round-trip a float32


def read_vfh_pcd(path: Path) -> NDArray[np.float32]:
    """The 308 values of the single `vfh` point of an ASCII PCD written by PCL."""
    lines = path.read_text().splitlines()
    header = {line.split()[0]: line.split()[1:] for line in lines if line and line[0].isalpha()}
    if header.get("FIELDS") != ["vfh"] or header.get("DATA") != ["ascii"]:
        raise ValueError(f"{path}: not an ASCII VFH PCD (FIELDS {header.get('FIELDS')})")
    start = next(i for i, line in enumerate(lines) if line.startswith("DATA")) + 1
    values = np.array(" ".join(lines[start:]).split(), dtype=np.float32)
    if len(values) != 308:
        raise ValueError(f"{path}: {len(values)} values, expected 308")
    return values


def pcl_vfh(points: ArrayLike, normals: ArrayLike) -> PclVfhRun:
    """`pcl_vfh_estimation` on the cloud (written to a temporary ASCII PCD first)."""
    tool = vfh_tool()
    if tool is None:
        raise FileNotFoundError(f"{VFH_TOOL} is not installed (Debian package pcl-tools)")
    with tempfile.TemporaryDirectory(prefix="knotlog-vfh-") as tmp:
        src, dst = Path(tmp) / "in.pcd", Path(tmp) / "out.pcd"
        write_ascii_pcd(src, points, normals)
        start = time.perf_counter()
        done = subprocess.run([tool, str(src), str(dst)], check=True, capture_output=True)
        elapsed = time.perf_counter() - start
        found = _COMPUTED.search(done.stdout.decode(errors="replace"))
        return PclVfhRun(read_vfh_pcd(dst), elapsed, float(found.group(1)) if found else None)
