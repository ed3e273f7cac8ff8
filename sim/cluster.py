"""Cluster connection for the Monte Carlo engine: a dask ``LocalCluster``, or an existing
scheduler named by ``--scheduler``, checked so that a bad address fails in one line
within about 15 s instead of a traceback or a hang.

An address is ``[tcp://|tls://]HOST:PORT``. Before dask is handed a ``tcp://`` address the
peer is probed on a plain socket: a dask scheduler writes its handshake (an 8-byte
little-endian length, then that many bytes) as soon as it accepts, so a peer that accepts
and never answers (a blackhole, an HTTP server waiting for a request) or answers
something else (a length no handshake has) is refused before dask reads it (dask would
wait for its own timeout per retry, or allocate whatever length the peer sent). Then the
client connects (10 s) and waits for a worker (:data:`WORKER_WAIT_S`).

Logs: dask's own worker-side messages ("Compute Failed" with a traceback, heartbeat
warnings of a loaded machine) are silenced in this process and in the local workers; a
failed run reaches the user as one ``bet: error:`` line naming the run (:func:`task_failure`).
"""

from __future__ import annotations

import ipaddress
import logging
import re
import socket
import struct
import threading
import time

from estimator.errors import InputError

CONNECT_S = 4.0
"""Seconds for the TCP connection and for the scheduler's handshake, each."""
WORKER_WAIT_S = 8.0
"""Seconds to wait for the scheduler to have at least one worker."""
MAX_HANDSHAKE_BYTES = 1 << 20
"""A dask handshake is a few hundred bytes; a longer announced length is not dask."""
SCHEMES = ("tcp", "tls")
_HOST = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*\.?$")
QUIET = {"distributed.worker": "critical", "distributed.core": "critical", "distributed.nanny": "critical",
         "distributed.scheduler": "error", "distributed.client": "error", "distributed.comm": "critical",
         "distributed.batched": "critical", "distributed.utils_perf": "critical",
         "distributed.worker.memory": "critical", "distributed.http.proxy": "critical",
         "bokeh": "critical", "tornado": "critical", "distributed": "error"}
"""dask logger levels for the command and its local workers (dask config ``logging``)."""


def parse_address(address: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a scheduler address, or InputError saying what is wrong."""
    flag = f"--scheduler {address!r}"
    text = address.strip()
    if not text:
        raise InputError(f"{flag}: empty address (give tcp://HOST:PORT, or leave --scheduler out "
                         f"for a local cluster)")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    scheme = scheme.lower()
    if scheme not in SCHEMES:
        raise InputError(f"{flag}: unknown protocol {scheme!r} (expected tcp://HOST:PORT or tls://HOST:PORT)")
    rest = rest.rstrip("/")
    if rest.startswith("["):                                  # [IPv6]:port
        host, _, port = rest[1:].partition("]:")
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise InputError(f"{flag}: {host!r} is not an IPv6 address") from None
    else:
        host, _, port = rest.rpartition(":")
        if not host:
            raise InputError(f"{flag}: not an address (expected tcp://HOST:PORT)")
        if not _HOST.match(host):
            raise InputError(f"{flag}: {host!r} is not a host name or IP address")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"{flag}: port {port!r} is not a number from 1 to 65535")
    return scheme, host, int(port)


def _resolve(host: str, port: int, flag: str) -> list:
    """getaddrinfo in a thread, bounded to CONNECT_S (a dead DNS server would block)."""
    box: dict = {}

    def lookup():
        try:
            box["info"] = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        except OSError as exc:
            box["error"] = exc
    worker = threading.Thread(target=lookup, daemon=True)
    worker.start()
    worker.join(CONNECT_S)
    if "info" in box:
        return box["info"]
    reason = "no answer from the name service" if worker.is_alive() else str(box["error"].strerror or box["error"])
    raise InputError(f"{flag}: cannot resolve {host} ({reason})")


def probe(address: str) -> str:
    """Check that a dask scheduler answers at ``address``; return the address for dask."""
    flag = f"--scheduler {address}"
    scheme, host, port = parse_address(address)
    info = _resolve(host, port, flag)
    family, kind, proto, _, sockaddr = info[0]
    with socket.socket(family, kind, proto) as sock:
        sock.settimeout(CONNECT_S)
        try:
            sock.connect(sockaddr)
        except socket.timeout:
            raise InputError(f"{flag}: no answer to a connection within {CONNECT_S:g} s") from None
        except OSError as exc:
            raise InputError(f"{flag}: cannot connect ({exc.strerror or exc.__class__.__name__})") from None
        if scheme == "tcp":
            head = _read_exactly(sock, 8, time.monotonic() + CONNECT_S, flag)
            (length,) = struct.unpack("<Q", head)
            if not 0 < length <= MAX_HANDSHAKE_BYTES:
                raise InputError(f"{flag}: the peer is not a dask scheduler (it answered "
                                 f"{head[:8]!r}, not a dask handshake)")
            _read_exactly(sock, length, time.monotonic() + CONNECT_S, flag)
    host_text = f"[{host}]" if ":" in host else host
    return f"{scheme}://{host_text}:{port}"


def _read_exactly(sock, n: int, deadline: float, flag: str) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise InputError(f"{flag}: the peer accepted the connection but sent no dask handshake "
                             f"within {CONNECT_S:g} s (not a dask scheduler?)")
        sock.settimeout(left)
        try:
            chunk = sock.recv(min(n - len(data), 65536))
        except socket.timeout:
            continue
        except OSError as exc:
            raise InputError(f"{flag}: the connection failed ({exc.strerror or exc.__class__.__name__})") from None
        if not chunk:
            raise InputError(f"{flag}: the peer closed the connection without a dask handshake "
                             f"(not a dask scheduler?)")
        data += chunk
    return data


def quiet_dask() -> None:
    """dask's loggers down to errors (worker tracebacks and heartbeat warnings silenced),
    here and — through the dask config the nannies pass on — in local worker processes."""
    import dask
    dask.config.set({"logging": dict(QUIET)})
    for name, level in QUIET.items():
        logging.getLogger(name).setLevel(level.upper())


def connect(workers: int | None, scheduler: str | None):
    """A dask Client: a LocalCluster of ``workers`` processes (no dashboard), or the
    given scheduler after :func:`probe`, with at least one worker. Returns (client, cluster)."""
    quiet_dask()
    from dask.distributed import Client, LocalCluster
    if scheduler is not None:
        address = probe(scheduler)
        try:
            client = Client(address, timeout=f"{CONNECT_S * 2:g}s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc.__class__.__name__})") from None
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except (TimeoutError, OSError):
            client.close()
            raise InputError(f"--scheduler {scheduler}: the scheduler has no workers (none within "
                             f"{WORKER_WAIT_S:g} s; start some with dask worker {address})") from None
        return client, None
    cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                           dashboard_address=None, worker_dashboard_address=None,
                           silence_logs=logging.CRITICAL,
                           # the scheduler's HTTP server (health routes) runs even without a
                           # dashboard: on a free loopback port, so never "Port 8787 is in use"
                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    return Client(cluster), cluster


def task_failure(label: str, exc: BaseException) -> InputError:
    """The one-line error of a run that failed on its worker, naming the run."""
    text = " ".join(str(exc).split()) or exc.__class__.__name__
    if not isinstance(exc, InputError):
        text = f"{exc.__class__.__name__}: {text}"
    return InputError(f"{label}: {text}")


def check_engine(workers: int | None, scheduler: str | None) -> None:
    """``--workers`` / ``--scheduler`` checked before any work (the address's form; whether a
    scheduler answers is checked by :func:`connect`)."""
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}: must be at least 1")
    if scheduler is not None:
        parse_address(scheduler)
