"""The platform in each episode's metadata: what numpy's SIMD runs follows the CPU (and
NPY_DISABLE_CPU_FEATURES), and `--resume` refuses to complete a recording made on another
platform, naming what differs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from knotlog_runner import REPO, run_knotlog
from mcap.reader import make_reader

from knotlog.recorder.log.dataset import difference
from knotlog.recorder.log.platform_info import describe, platform_info

TINY = ("--episodes", "1", "--max-steps", "1", "--seed", "0")


def record(out: Path, *args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return run_knotlog("record", "--out", str(out), *args, env=env)


def recorded_platform(path: Path) -> dict[str, object]:
    with open(path, "rb") as f:
        (meta,) = [m.metadata for m in make_reader(f).iter_metadata() if m.name == "episode"]
    return dict(json.loads(meta["platform"]))


def test_numpys_baseline_simd_is_recorded_as_another_platform_that_resume_refuses(
    tmp_path: Path,
) -> None:
    """With the dispatched SIMD targets turned off (X86_V3 on an AVX2 machine: numpy's
    baseline code, as an older CPU runs it) the file says so, and a normal `--resume`
    of that recording stops in one line naming the difference."""
    here = platform_info()
    dispatched = here["simd"]["dispatched"]
    if not dispatched:
        pytest.skip("numpy dispatches no optional SIMD target on this CPU")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NPY_")}
    out = tmp_path / "logs"
    baseline_env = {**env, "NPY_DISABLE_CPU_FEATURES": ",".join(dispatched)}
    done = record(out, *TINY, env=baseline_env)
    assert done.returncode == 0, done.stderr
    recorded = recorded_platform(out / "episode-0.mcap")
    assert recorded["simd"] == {"baseline": here["simd"]["baseline"], "dispatched": []}
    assert {k: v for k, v in recorded.items() if k != "simd"} == {
        k: v for k, v in here.items() if k != "simd"
    }
    done = record(out, "--resume", *TINY, env=env)
    assert done.returncode == 1 and done.stderr.count("\n") == 1
    expected = f"(platform.simd.dispatched [], now {json.dumps(dispatched)}): "
    assert f"{out / 'episode-0.mcap'} was recorded on another platform {expected}" in done.stderr
    assert done.stderr.rstrip().endswith("or use --overwrite")


def test_a_refusal_names_only_the_fields_that_differ() -> None:
    here = platform_info()
    other = {**here, "numpy": "2.3.5", "blas": here["blas"]}
    now, then = json.dumps(here), json.dumps(other)
    assert difference("platform", then, now) == f"platform.numpy '2.3.5', now '{here['numpy']}'"
    assert difference("platform", None, now) == "platform not recorded"
    assert difference("simulator", "pybullet 3.2.6", "pybullet 3.2.7") == (
        "simulator 'pybullet 3.2.6', now 'pybullet 3.2.7'"
    )
    assert difference("settings", '{"a":1,"b":{"c":2}}', '{"b":{"c":3},"d":4}') == (
        "settings.a 1, now absent; settings.b.c 2, now 3; settings.d absent, now 4"
    )


def test_the_platform_reads_as_one_line_and_unknown_values_as_they_are() -> None:
    line = describe(json.dumps(platform_info()))
    assert "\n" not in line and line.startswith(f"{platform_info()['machine']}, SIMD ")
    assert describe(None) == "not recorded"
    assert describe("{not json") == "{not json"


def test_the_blas_kernels_follow_the_cpu_openblas_chose_them_for() -> None:
    """OPENBLAS_CORETYPE makes OpenBLAS take another CPU's kernels (which changes the
    episodes: docs/reproducibility.md), and the platform says so."""
    if {lib["library"] for lib in platform_info()["blas"]} != {"openblas"}:
        pytest.skip("numpy and scipy do not both use OpenBLAS here")
    code = "import json; from recorder.log import platform_info as p; print(json.dumps(p.blas()))"
    env = {**os.environ, "OPENBLAS_CORETYPE": "Nehalem"}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env, check=True
    )
    assert {lib["kernels"] for lib in json.loads(done.stdout)} == {"Nehalem"}
