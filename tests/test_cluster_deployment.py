"""Issue 21 acceptance: the cluster deployed the way README tells users — a ``dask
scheduler`` and ``dask worker`` processes (loopback, random free ports, no dashboard) —
runs a Monte Carlo through ``--scheduler``; the only worker is killed mid-run and a new one
started: the result is identical, bit for bit, to a local run."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import h5py
from test_cluster_connection import free_port
from test_montecarlo import assert_identical, wait_for

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "scenarios" / "sts1_nominal.yaml")
DASK = str(Path(sys.executable).with_name("dask"))
SHORT = ["--set", "truth.end.time_s=570", "--set", "sensors.tracking.start_s=455", "--set",
         "sensors.tracking.stations=[{name: WAKE, latitude_deg: 21.8, longitude_deg: 170.5, altitude_m: 10.0}]"]
N = 4
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}       # the workers import this tree's sim/, as the command


def content(path: Path) -> dict:
    """Every dataset and attribute of a Monte Carlo file but the timings."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
            for k, v in obj.attrs.items():
                if k != "timing_json":
                    out[f"{name}@{k}"] = v
        f.visititems(visit)
        for k, v in f.attrs.items():
            out[f"@{k}"] = v
    return out


def start_worker(address: str) -> subprocess.Popen:
    return subprocess.Popen([DASK, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                             "--host", "127.0.0.1"], cwd=ROOT, env=ENV, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def bet(*argv) -> list[str]:
    return [sys.executable, "-m", "sim.cli", "montecarlo", SCENARIO, *SHORT, "-n", str(N), "--no-progress", *argv]


def test_scheduler_and_workers_of_readme_with_a_worker_killed_mid_run(tmp_path):
    local = tmp_path / "local.h5"
    proc = subprocess.run(bet("-o", str(local), "--workers", "2"), cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                 cwd=ROOT, env=ENV, start_new_session=True,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = []
    run = None
    try:
        def listening():
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", port)) == 0
        wait_for(listening, 60, "the dask scheduler")
        workers.append(start_worker(address))
        out = tmp_path / "cluster.h5"
        runs = out.with_name(out.name + ".runs")
        run = subprocess.Popen(bet("-o", str(out), "--scheduler", address), cwd=ROOT, env=ENV,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for(lambda: len(list(runs.glob("run-*.h5"))) >= 1, 300, "the first committed run")
        done_before = len(list(runs.glob("run-*.h5")))
        os.killpg(workers[0].pid, signal.SIGKILL)              # the only worker dies mid-run
        workers[0].wait(timeout=30)
        assert done_before < N
        time.sleep(2)
        workers.append(start_worker(address))                 # a new one joins
        _, err = run.communicate(timeout=600)
        assert run.returncode == 0, err
        assert_identical(content(local), content(out))
    finally:
        if run is not None and run.poll() is None:
            run.kill()
        for p in (*workers, scheduler):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=30)
