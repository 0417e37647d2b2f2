"""`knotlog review --serve`: rerun's web viewer and gRPC proxy listen on 127.0.0.1 only
unless `--bind` widens them (with a warning), port numbers are checked, and the server
stops with knotlog (Ctrl-C, or even SIGKILL)."""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import psutil
import pytest
from knotlog_runner import knotlog, start_knotlog


@pytest.fixture(scope="module")
def episode_file(recorded_one_worker: Path) -> Path:
    return sorted(recorded_one_worker.glob("episode-*.mcap"))[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Serving:
    process: subprocess.Popen[str]
    url: str
    grpc_port: int
    web_port: int

    def listening(self) -> set[tuple[str, int]]:
        """(address, port) of every listening TCP socket of knotlog and its children."""
        parent = psutil.Process(self.process.pid)
        found = set()
        for proc in [parent, *parent.children(recursive=True)]:
            for conn in proc.net_connections(kind="tcp"):
                if conn.status == psutil.CONN_LISTEN:
                    found.add((conn.laddr.ip, conn.laddr.port))
        return found

    def server_pids(self) -> list[int]:
        return [p.pid for p in psutil.Process(self.process.pid).children(recursive=True)]


@pytest.fixture
def serve(episode_file: Path) -> Iterator[Callable[..., Serving]]:
    """Start `knotlog review EPISODE --serve ...` on free ports; the test gets a function
    that takes extra options and returns a `Serving` once the URL is printed. The process
    runs in a session of its own, and the whole session is killed at teardown."""
    started: list[subprocess.Popen[str]] = []

    def start(*options: str) -> Serving:
        grpc_port, web_port = _free_port(), _free_port()
        ports = ("--grpc-port", str(grpc_port), "--web-port", str(web_port))
        process = start_knotlog("review", str(episode_file), "--serve", *ports, *options)
        started.append(process)
        lines: queue.Queue[str] = queue.Queue()
        stdout = process.stdout
        assert stdout is not None
        threading.Thread(target=lambda: [lines.put(t) for t in stdout], daemon=True).start()
        while True:
            line = lines.get(timeout=60)
            if line.startswith("serving the rerun web viewer at "):
                return Serving(process, line.split(" at ", 1)[1].strip(), grpc_port, web_port)

    yield start
    for process in started:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        process.communicate(timeout=30)


def _gone(pids: list[int], timeout: float = 15) -> bool:
    deadline = time.monotonic() + timeout
    while any(psutil.pid_exists(p) and psutil.Process(p).status() != "zombie" for p in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def test_serve_listens_on_127_0_0_1_only_and_stops_cleanly_on_ctrl_c(
    serve: Callable[..., Serving],
) -> None:
    served = serve()
    assert served.url.startswith(
        f"http://localhost:{served.web_port}/?url=rerun%2Bhttp%3A%2F%2Flocalhost"
    )
    assert served.listening() == {
        ("127.0.0.1", served.grpc_port),
        ("127.0.0.1", served.web_port),
    }
    with urllib.request.urlopen(f"http://127.0.0.1:{served.web_port}/", timeout=10) as page:
        assert page.status == 200
    servers = served.server_pids()
    assert servers
    served.process.send_signal(signal.SIGINT)
    _, err = served.process.communicate(timeout=30)
    assert served.process.returncode == 0
    assert "Traceback" not in err and "stopped serving" in err
    assert _gone(servers)


def test_bind_widens_serving_with_a_warning_line(serve: Callable[..., Serving]) -> None:
    served = serve("--bind", "0.0.0.0")
    assert served.listening() == {("0.0.0.0", served.grpc_port), ("0.0.0.0", served.web_port)}
    served.process.send_signal(signal.SIGTERM)
    _, err = served.process.communicate(timeout=30)
    warnings = [line for line in err.splitlines() if line.startswith("knotlog: warning: ")]
    assert warnings == [
        "knotlog: warning: --bind 0.0.0.0: the viewer and the recording are served beyond "
        "this machine, to every host that can reach any address of this machine on ports "
        f"{served.grpc_port} and {served.web_port}"
    ]
    assert served.process.returncode == 0


def test_the_server_stops_when_knotlog_is_killed(serve: Callable[..., Serving]) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("the parent-death signal is Linux's")
    served = serve()
    servers = served.server_pids()
    assert servers
    served.process.send_signal(signal.SIGKILL)  # knotlog alone, not its process group
    served.process.wait(timeout=30)
    assert _gone(servers)


@pytest.mark.parametrize(
    ("option", "value"),
    [("--grpc-port", "70000"), ("--web-port", "0"), ("--grpc-port", "-1"), ("--web-port", "x")],
)
def test_port_numbers_outside_1_to_65535_are_usage_errors_naming_the_value(
    episode_file: Path, capsys: pytest.CaptureFixture[str], option: str, value: str
) -> None:
    run = knotlog(capsys, "review", str(episode_file), "--serve", option, value)
    assert run.code == 2 and run.out == ""
    assert run.err == (
        f"knotlog: error: argument {option}: expected a port number in 1..65535, got '{value}'\n"
    )


def test_bind_takes_an_ip_address_and_the_two_ports_must_differ(
    episode_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = knotlog(capsys, "review", str(episode_file), "--serve", "--bind", "everywhere")
    assert run.code == 2
    assert run.err == (
        "knotlog: error: argument --bind: expected an IP address such as 127.0.0.1, "
        "got 'everywhere'\n"
    )
    same = ("--grpc-port", "9999", "--web-port", "9999")
    run = knotlog(capsys, "review", str(episode_file), "--serve", *same)
    assert run.code == 2
    assert run.err == "knotlog: error: --grpc-port and --web-port are both 9999; give two ports\n"
