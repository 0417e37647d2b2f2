"""Where a review recording goes: an .rrd file, rerun's web viewer served on loopback
(`serving`), or a spawned native viewer. The sink is attached before anything is logged."""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from knotlog.analysis.review import serving
from knotlog.core import output_files
from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened, printable

APPLICATION_ID = "knotlog_review"
_NAMESPACE = uuid.UUID("6f1d7c52-2a55-4d55-9a3e-7b0c7f9e1a10")  # knotlog review recordings


@dataclass(frozen=True)
class Sink:
    kind: str  # "save", "serve" or "spawn"
    path: Path | None = None  # for "save"
    grpc_port: int = 9876
    web_port: int = 9090
    bind: str = serving.LOOPBACK  # for "serve"
    partial: Path | None = None  # for "save", inside `delivered`: the file being written


@contextlib.contextmanager
def delivered(sink: Sink) -> Iterator[Sink]:
    """The sink to stream to inside the block: for "save", one writing a temporary file
    next to `sink.path`, renamed to it when the block ends normally and removed when it
    raises, so a failed or interrupted review never leaves a truncated .rrd (the file is
    made at once, so a path that cannot be written fails before anything is read)."""
    if sink.kind != "save":
        yield sink
        return
    assert sink.path is not None
    with output_files.writing(sink.path) as partial:
        yield replace(sink, partial=partial)


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def recording_id(*parts: str) -> uuid.UUID:
    """A recording id fixed by what is reviewed (file contents, steps), not by the run."""
    return uuid.uuid5(_NAMESPACE, "\n".join(parts))


def open_recording(
    sink: Sink, *, name: str, rec_id: uuid.UUID, blueprint: rrb.Blueprint
) -> tuple[rr.RecordingStream, serving.Served | None]:
    """A new recording stream (never the global one) attached to `sink`, and for "serve"
    the server it streams to."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=rec_id, send_properties=False)
    served = _attach(rec, sink, blueprint)
    rec.send_recording_name(name)
    return rec, served


def _attach(rec: rr.RecordingStream, sink: Sink, blueprint: rrb.Blueprint) -> serving.Served | None:
    if sink.kind == "save":
        assert sink.partial is not None, "a save sink is written inside `delivered`"
        try:
            rec.save(sink.partial, default_blueprint=blueprint)
        except Exception as e:
            raise KnotlogError(f"cannot write {printable(sink.path)}: {flattened(e)}") from e
        return None
    if sink.kind == "spawn":
        viewer = Path(sys.executable).with_name("rerun")  # rerun-sdk's, in this environment
        if shutil.which("rerun") is None and viewer.is_file():
            os.environ["PATH"] = f"{viewer.parent}{os.pathsep}{os.environ.get('PATH', '')}"
        try:
            rec.spawn(default_blueprint=blueprint)
        except Exception as e:
            raise KnotlogError(f"cannot spawn the rerun viewer: {flattened(e)}") from e
        return None
    return serving.start(
        rec, bind=sink.bind, grpc_port=sink.grpc_port, web_port=sink.web_port, blueprint=blueprint
    )


def close(rec: rr.RecordingStream, sink: Sink) -> None:
    """Flush everything to the sink and close it; one line when that fails."""
    try:
        rec.flush(timeout_sec=60)
    except Exception as e:
        with contextlib.suppress(Exception):
            rec.disconnect()
        what = f"cannot write {printable(sink.path)}: " if sink.kind == "save" else ""
        raise KnotlogError(f"{what}the recording could not be delivered: {flattened(e)}") from e
    rec.disconnect()
