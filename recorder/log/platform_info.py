"""The platform an episode is recorded on, for its `platform` metadata: Python, the CPU
architecture, the versions of the numerical libraries, the SIMD code numpy runs and the
BLAS kernels. The same seed gives byte-identical episodes on the same platform only (see
docs/reproducibility.md), so every file says what it was recorded on, and `--resume`
refuses to complete a recording on another platform."""

from __future__ import annotations

import functools
import importlib
import json
import platform
from importlib.metadata import version
from typing import Any

PACKAGES = ("numpy", "scipy", "open3d", "pybullet")  # the libraries an episode's bytes follow


def platform_info() -> dict[str, Any]:
    """{"python", "machine", "numpy", "scipy", "open3d", "pybullet": version strings,
    "simd": {"baseline": [...], "dispatched": [...]}, "blas": [{"library", "version",
    "kernels"}, ...]}: the same in every process of one machine and environment."""
    return dict(json.loads(_platform_json()))


@functools.cache
def _platform_json() -> str:
    return json.dumps(
        {
            "python": platform.python_version(),
            "machine": platform.machine(),
            **{name: version(name) for name in PACKAGES},
            "simd": simd(),
            "blas": blas(),
        }
    )


def simd() -> dict[str, list[str]]:
    """numpy's SIMD code: `baseline`, the extensions numpy was built to require, and
    `dispatched`, those of its optional targets that run here (what the CPU supports,
    less what `NPY_DISABLE_CPU_FEATURES` turns off): `np.show_runtime()`'s "found"."""
    try:
        umath: Any = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:  # numpy < 2
        umath = importlib.import_module("numpy.core._multiarray_umath")
    enabled = umath.__cpu_features__
    return {
        "baseline": [str(f) for f in umath.__cpu_baseline__],
        "dispatched": [str(f) for f in umath.__cpu_dispatch__ if enabled.get(f)],
    }


def blas() -> list[dict[str, str]]:
    """numpy's and scipy's BLAS libraries: each library, its version and the kernels it
    chose for this CPU (OpenBLAS's core type, e.g. "Haswell"; `OPENBLAS_CORETYPE` sets it)."""
    from threadpoolctl import threadpool_info

    importlib.import_module("scipy.linalg")  # loads scipy's BLAS and numpy's: the same two
    # libraries in every process, whatever else it has imported

    found = {
        (str(lib["internal_api"]), str(lib.get("version")), str(lib.get("architecture")))
        for lib in threadpool_info()
        if lib.get("user_api") == "blas"
    }
    return [{"library": a, "version": v, "kernels": k} for a, v, k in sorted(found)]


def describe(text: str | None) -> str:
    """The `platform` metadata in one line (`knotlog info`), e.g. "x86_64, SIMD X86_V3
    (baseline X86_V2), BLAS Haswell; python 3.11.7, numpy 2.4.6, scipy 1.17.1, ..."."""
    if text is None:
        return "not recorded"
    try:
        info = json.loads(text)
        baseline, dispatched = info["simd"]["baseline"], info["simd"]["dispatched"]
        simd_text = (
            f"{dispatched[-1]} (baseline {'+'.join(baseline)})"
            if dispatched
            else f"{'+'.join(baseline) or 'none'} (baseline only)"
        )
        kernels = "/".join(sorted({lib["kernels"] for lib in info["blas"]})) or "-"
        versions = ", ".join(f"{name} {info[name]}" for name in ("python", *PACKAGES))
        return f"{info['machine']}, SIMD {simd_text}, BLAS {kernels}; {versions}"
    except (ValueError, KeyError, TypeError, IndexError, RecursionError):
        return text
