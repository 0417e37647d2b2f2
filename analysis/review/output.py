"""Where a review recording goes: an .rrd file, rerun's web viewer served from this
process, or a spawned native viewer. The sink is attached before anything is logged."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from urllib.parse import quote

import rerun as rr
import rerun.blueprint as rrb

from recorder.exceptions import KnotlogError

APPLICATION_ID = "knotlog_review"
_NAMESPACE = uuid.UUID("6f1d7c52-2a55-4d55-9a3e-7b0c7f9e1a10")  # knotlog review recordings


@dataclass(frozen=True)
class Sink:
    kind: str  # "save", "serve" or "spawn"
    path: Path | None = None  # for "save"
    grpc_port: int = 9876
    web_port: int = 9090


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def recording_id(*parts: str) -> uuid.UUID:
    """A recording id fixed by what is reviewed (file contents, steps), not by the run."""
    return uuid.uuid5(_NAMESPACE, "\n".join(parts))


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def open_recording(
    sink: Sink, *, name: str, rec_id: uuid.UUID, blueprint: rrb.Blueprint
) -> tuple[rr.RecordingStream, str | None]:
    """A new recording stream (never the global one) attached to `sink`, and for "serve"
    the web viewer's URL."""
    if sink.kind == "save":  # checked first: a stream that cannot be saved warns at exit
        assert sink.path is not None
        try:
            sink.path.parent.mkdir(parents=True, exist_ok=True)
            with open(sink.path, "ab"):
                pass
        except OSError as e:
            raise KnotlogError(f"cannot write {sink.path}: {e.strerror or e}") from e
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=rec_id, send_properties=False)
    url = _attach(rec, sink, blueprint)
    rec.send_recording_name(name)
    return rec, url


def _attach(rec: rr.RecordingStream, sink: Sink, blueprint: rrb.Blueprint) -> str | None:
    if sink.kind == "save":
        assert sink.path is not None
        try:
            rec.save(sink.path, default_blueprint=blueprint)
        except Exception as e:
            raise KnotlogError(f"cannot write {sink.path}: {_one_line(e)}") from e
        return None
    if sink.kind == "spawn":
        viewer = Path(sys.executable).with_name("rerun")  # rerun-sdk's, in this environment
        if shutil.which("rerun") is None and viewer.is_file():
            os.environ["PATH"] = f"{viewer.parent}{os.pathsep}{os.environ.get('PATH', '')}"
        try:
            rec.spawn(default_blueprint=blueprint)
        except Exception as e:
            raise KnotlogError(f"cannot spawn the rerun viewer: {_one_line(e)}") from e
        return None
    for port, option in ((sink.grpc_port, "--grpc-port"), (sink.web_port, "--web-port")):
        if not _port_free(port):
            raise KnotlogError(f"port {port} is in use; choose another with {option}")
    grpc_url = rec.serve_grpc(grpc_port=sink.grpc_port, default_blueprint=blueprint)
    try:
        rr.serve_web_viewer(web_port=sink.web_port, open_browser=False, connect_to=grpc_url)
    except Exception as e:
        rec.disconnect()
        raise KnotlogError(f"cannot serve the web viewer: {_one_line(e)}") from e
    grpc_url = grpc_url.replace("127.0.0.1", "localhost")
    return f"http://localhost:{sink.web_port}/?url={quote(grpc_url, safe='')}"


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def close(rec: rr.RecordingStream) -> None:
    """Flush everything to the sink and close it; one line when that fails."""
    try:
        rec.flush(timeout_sec=60)
    except Exception as e:
        with contextlib.suppress(Exception):
            rec.disconnect()
        raise KnotlogError(f"the recording could not be delivered: {_one_line(e)}") from e
    rec.disconnect()


def _stop(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def serve_until_interrupted(rec: rr.RecordingStream, url: str) -> int:
    """Print the viewer's URL and keep serving until Ctrl-C or SIGTERM; exit status 0."""
    print(f"serving the rerun web viewer at {url}", flush=True)
    print("press Ctrl-C to stop", file=sys.stderr, flush=True)
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        rec.flush(timeout_sec=60)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("stopped serving", file=sys.stderr, flush=True)
    except Exception as e:
        raise KnotlogError(f"serving failed: {_one_line(e)}") from e
    finally:
        signal.signal(signal.SIGTERM, previous)
        with contextlib.suppress(Exception):
            rec.disconnect()
    return 0
