"""Class 4 of issue 21: bad cluster addresses fail in one line, exit 2, within ~15 s —
against real loopback peers (a socket that accepts and never answers, a plain HTTP
server, a real ``dask scheduler`` with no workers), all on 127.0.0.1."""

from __future__ import annotations

import http.server
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimator.errors import InputError
from sim.cli import main
from sim.cluster import parse_address

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "scenarios" / "sts1_nominal.yaml")
DASK = str(Path(sys.executable).with_name("dask"))
BOUND_S = 15.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def refused(capsys, tmp_path, address: str, needle: str) -> None:
    """The montecarlo command with ``--scheduler address``: exit 2 within BOUND_S, one
    line naming the address and ``needle``, nothing written."""
    start = time.monotonic()
    code = main(["montecarlo", SCENARIO, "-n", "1", "-o", str(tmp_path / "mc.h5"),
                 "--scheduler", address, "--no-progress"])
    elapsed = time.monotonic() - start
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert elapsed < BOUND_S, elapsed
    assert len(err) == 1 and err[0].startswith("bet: error: ") and needle in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("address, needle", [
    ("garbage!!", "not an address"), ("foo://127.0.0.1:8786", "unknown protocol 'foo'"),
    ("", "empty address"), ("   ", "empty address"), ("tcp://127.0.0.1:0", "port '0'"),
    ("tcp://127.0.0.1:99999", "port '99999'"), ("tcp://exa mple:1", "not a host name"),
    ("tcp://[zz::1]:8786", "not an IPv6 address"),
])
def test_malformed_addresses(capsys, tmp_path, address, needle):
    refused(capsys, tmp_path, address, needle)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_any_text_is_parsed_or_refused_in_one_line(text):
    """Property: parse_address never raises anything but a one-line InputError."""
    try:
        scheme, host, port = parse_address(text)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("--scheduler")
    else:
        assert scheme in ("tcp", "tls") and host and 0 < port < 65536


def test_closed_port(capsys, tmp_path):
    refused(capsys, tmp_path, f"tcp://127.0.0.1:{free_port()}", "cannot connect")


def test_peer_that_accepts_and_never_answers(capsys, tmp_path):
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        port = server.getsockname()[1]
        refused(capsys, tmp_path, f"tcp://127.0.0.1:{port}", "no dask handshake")


def test_plain_http_server(capsys, tmp_path):
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        refused(capsys, tmp_path, f"tcp://127.0.0.1:{httpd.server_address[1]}", "not a dask scheduler")
    finally:
        httpd.shutdown()


def test_peer_that_answers_garbage(capsys, tmp_path):
    """A non-dask peer that talks first: its bytes read as a dask frame length would be
    exabytes; refused without allocating."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        port = server.getsockname()[1]

        def talk():
            conn, _ = server.accept()
            with conn:
                conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")
                time.sleep(3)
        threading.Thread(target=talk, daemon=True).start()
        refused(capsys, tmp_path, f"tcp://127.0.0.1:{port}", "not a dask scheduler")


def test_real_scheduler_without_workers(capsys, tmp_path):
    port = free_port()
    proc = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while True:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert time.monotonic() < deadline and proc.poll() is None, "dask scheduler did not start"
            time.sleep(0.2)
        refused(capsys, tmp_path, f"tcp://127.0.0.1:{port}", "no workers")
    finally:
        proc.terminate()
        proc.wait(timeout=30)
