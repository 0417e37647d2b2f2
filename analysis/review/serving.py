"""`review --serve`: rerun's web viewer and its gRPC proxy, listening on loopback unless
`--bind` widens it, fed by this process's recording stream.

rerun-sdk's own `serve_grpc` and `serve_web_viewer` (checked in 0.46.1) take ports but no
bind address and listen on 0.0.0.0. The `rerun` program binds where told (`--serve-web --bind
ADDRESS`), so the server is that program, run as a child of this process, and the recording
stream connects to it (`connect_grpc`). The child stops with this process: on Ctrl-C (it is
in the same process group), on SIGTERM and on any error (`stop`), and on Linux even when
this process is killed (its parent-death signal is SIGTERM).
"""

from __future__ import annotations

import contextlib
import importlib.util
import ipaddress
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO
from urllib.parse import quote

import rerun as rr
import rerun.blueprint as rrb

from knotlog.core.errors import KnotlogError
from knotlog.core.terminal import flattened

LOOPBACK = "127.0.0.1"
SERVER_MEMORY_LIMIT = "1GiB"  # what rerun-sdk's serve_grpc buffers for late viewers
START_TIMEOUT_S = 30.0
# Run in a fresh interpreter (not in a preexec_fn, unsafe with rerun's threads): ask for
# SIGTERM when the parent (argv[1]) dies, unless it already has, then become the program.
_WITH_PARENT_DEATH_SIGNAL = (
    "import ctypes, os, signal, sys; "
    "ctypes.CDLL(None).prctl(1, signal.SIGTERM); "  # 1: PR_SET_PDEATHSIG
    "os.getppid() == int(sys.argv[1]) or sys.exit(1); "
    "os.execv(sys.argv[2], sys.argv[2:])"
)


def is_loopback(address: str) -> bool:
    return ipaddress.ip_address(address).is_loopback


def reached(address: str) -> str:
    """Where a server bound to `address` can be reached from, in words."""
    return (
        "any address of this machine" if ipaddress.ip_address(address).is_unspecified else address
    )


def _family(address: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ipaddress.ip_address(address).version == 6 else socket.AF_INET


def port_free(address: str, port: int) -> bool:
    with socket.socket(_family(address), socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((address, port))
        except OSError:
            return False
    return True


def _reachable(address: str) -> str:
    """Where this machine reaches a server bound to `address`."""
    if ipaddress.ip_address(address).is_unspecified:
        return "::1" if ipaddress.ip_address(address).version == 6 else LOOPBACK
    return address


def _literal(address: str) -> str:
    """`address` as the host part of a URL."""
    return f"[{address}]" if ipaddress.ip_address(address).version == 6 else address


def _shown(address: str) -> str:
    """The host a viewer URL names: `localhost` for the usual loopback addresses and for
    every interface, else the address itself."""
    ip = ipaddress.ip_address(address)
    usual = ip in (ipaddress.ip_address(LOOPBACK), ipaddress.ip_address("::1"))
    return "localhost" if usual or ip.is_unspecified else _literal(address)


def _rerun_program() -> Path:
    """The `rerun` executable itself (the `rerun` on PATH is a Python wrapper that would not
    pass signals on)."""
    spec = importlib.util.find_spec("rerun_cli")
    program = Path(spec.origin).with_name("rerun") if spec and spec.origin else None
    if program is None or not program.is_file():
        raise KnotlogError("cannot serve: rerun-sdk's `rerun` program (rerun_cli) is missing")
    return program


@dataclass
class Served:
    url: str  # the web viewer's, connected to the recording
    process: subprocess.Popen[bytes]
    log: IO[bytes]  # the server's output, read when it fails

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.log.close()

    def failure(self) -> str:
        """The last line the server wrote, for an error message."""
        self.log.seek(0)
        lines = self.log.read().decode(errors="replace").strip().splitlines()
        return " ".join(lines[-1].split()) if lines else "no output"


def _wait_until_listening(served: Served, address: str, ports: tuple[int, ...]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    for port in ports:
        while True:
            if served.process.poll() is not None:
                raise KnotlogError(
                    f"the rerun server exited with status {served.process.returncode}: "
                    f"{served.failure()}"
                )
            with contextlib.suppress(OSError), socket.create_connection((address, port), 0.5):
                break
            if time.monotonic() > deadline:
                raise KnotlogError(f"the rerun server did not listen on port {port} in time")
            time.sleep(0.05)


def start(
    rec: rr.RecordingStream, *, bind: str, grpc_port: int, web_port: int, blueprint: rrb.Blueprint
) -> Served:
    """Start the rerun server on `bind`, connect `rec` to it, and return it with the URL."""
    for port, option in ((grpc_port, "--grpc-port"), (web_port, "--web-port")):
        if not port_free(bind, port):
            raise KnotlogError(f"port {port} on {bind} is in use; choose another with {option}")
    command = [
        str(_rerun_program()),
        "--serve-web",
        *("--bind", bind, "--port", str(grpc_port), "--web-viewer-port", str(web_port)),
        *("--server-memory-limit", SERVER_MEMORY_LIMIT),
    ]
    if sys.platform.startswith("linux"):
        command = [sys.executable, "-c", _WITH_PARENT_DEATH_SIGNAL, str(os.getpid()), *command]
    log = tempfile.TemporaryFile()  # noqa: SIM115 - the server's; Served.stop closes it
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=log)
    grpc_url = f"rerun+http://{_shown(bind)}:{grpc_port}/proxy"
    url = f"http://{_shown(bind)}:{web_port}/?url={quote(grpc_url, safe='')}"
    served = Served(url, process, log)
    try:
        here = _reachable(bind)
        _wait_until_listening(served, here, (grpc_port, web_port))
        # an address, not `localhost`, which may resolve to an address it does not listen on
        rec.connect_grpc(
            f"rerun+http://{_literal(here)}:{grpc_port}/proxy", default_blueprint=blueprint
        )
    except BaseException:
        served.stop()
        raise
    return served


@contextlib.contextmanager
def stopped_on_error(served: Served | None) -> Iterator[None]:
    """Stop the server when what runs inside fails (logging the recording, say)."""
    try:
        yield
    except BaseException:
        if served is not None:
            served.stop()
        raise


def _stop(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def serve_until_interrupted(rec: rr.RecordingStream, served: Served) -> int:
    """Print the viewer's URL and keep serving until Ctrl-C or SIGTERM (exit status 0), or
    until the server stops by itself (one line, exit status 1)."""
    print(f"serving the rerun web viewer at {served.url}", flush=True)
    print("press Ctrl-C to stop", file=sys.stderr, flush=True)
    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        try:
            rec.flush(timeout_sec=60)
        except Exception as e:
            raise KnotlogError(f"serving failed: {flattened(e)}") from e
        status = served.process.wait()
        raise KnotlogError(f"the rerun server stopped (status {status}): {served.failure()}")
    except KeyboardInterrupt:
        print("stopped serving", file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
        with contextlib.suppress(Exception):
            rec.disconnect()
        served.stop()
    return 0
