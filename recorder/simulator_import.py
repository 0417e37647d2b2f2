"""Simulator modules imported on first use: pybullet and open3d load slowly and print on
import, so commands import them only when they run, through `simulator_import`."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

from knotlog.core.errors import KnotlogError


@contextlib.contextmanager
def simulator_import() -> Iterator[None]:
    """Wrap imports of simulator modules: a missing module becomes a `KnotlogError`, and
    what C code writes to fd 2 meanwhile (pybullet's build banner) is hidden."""
    quiet = "pybullet" not in sys.modules
    if quiet:
        sys.stderr.flush()
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
    try:
        yield
    except ImportError as e:
        raise KnotlogError(f"cannot load the simulator: {e}") from e
    finally:
        if quiet:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)
