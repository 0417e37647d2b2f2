"""Machine-readable benchmark results: `bench/results/<name>.json`, each with the machine,
the versions and the date it was measured on, from which docs/performance.md is made
(`python -m bench.page`). A benchmark calls `write(name, rows)` at its end."""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict[str, Any]:
    """CPU model, cores, load, and the numerical libraries (recorder's platform record)."""
    from knotlog.recorder.log.platform_info import platform_info

    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": model or platform.processor(),
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "system": f"{platform.system()} {platform.release()}",
        **platform_info(),
    }


def commit() -> str:
    try:
        done = subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=RESULTS.parent.parent,
            capture_output=True,
            text=True,
            check=True,
        )
        return done.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write(name: str, rows: list[dict[str, Any]], *, command: str, folder: Path = RESULTS) -> Path:
    """Write `rows` (each {"quantity", "value", "unit", ...}) with their context to
    `folder/<name>.json` (a smoke run passes a scratch folder, so bench/results keeps the
    full-size figures)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    record = {
        "benchmark": name,
        "command": command,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": commit(),
        "machine": machine(),
        "rows": rows,
    }
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path
