"""`bet montecarlo` on a real dask LocalCluster (2 worker processes), real JSBSim, real HDF5:
kills and resume, scheduler address, single-run reproduction, statistics, bad input."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import psutil
import pytest
from scipy.stats import chi2

from sim.cli import main
from sim.montecarlo import run_seed, statistics

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "scenarios" / "sts1_nominal.yaml")
BET = str(Path(sys.executable).with_name("bet"))
N = 4


def datasets(path: Path) -> dict:
    """Every dataset and the statistics / per-run summaries (timing excluded) of a file."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        out["statistics_json"] = f["montecarlo"].attrs["statistics_json"]
        for k in f["montecarlo/runs"]:
            out[f"summary/{k}"] = f[f"montecarlo/runs/{k}"].attrs["summary_json"]
    return out


def assert_identical(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), key
        else:
            assert a[key] == b[key], key


def wait_for(predicate, timeout=300.0, what=""):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def runs_done(out: Path) -> int:
    return len(list(out.with_name(out.name + ".runs").glob("run-*.h5")))


def command(out: Path, *extra):
    return [BET, "montecarlo", SCENARIO, "-n", str(N), "-o", str(out), "--workers", "2", "--no-progress", *extra]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "mc.h5"
    proc = subprocess.run(command(out, "--json"), capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_json_and_file_layout(uninterrupted):
    out, stats = uninterrupted
    assert stats["runs"] == N
    assert set(stats["sigma_ratio"]) == {"pos", "vel", "att"}
    assert 0.0 <= stats["nees_in_band_fraction"] <= 1.0
    for key in ("pos_rms_m", "tracked_pos_rms_m", "within_3sigma_fraction"):
        assert set(stats["bet"][key]) == {"mean", "p50", "p95"} and set(stats["filter"][key]) == {"mean", "p50", "p95"}
    assert stats["timing"]["wall_s"] > 0
    print("\n", {k: stats[k] for k in ("sigma_ratio", "nees_in_band_fraction", "timing")})
    with h5py.File(out, "r") as f:
        assert sorted(f["montecarlo/runs"].keys(), key=int) == [str(k) for k in range(N)]
        seeds = [int(f[f"montecarlo/runs/{k}"].attrs["seed"]) for k in range(N)]
    assert seeds == [run_seed(1, k) for k in range(N)] and len(set(seeds)) == N
    assert not out.with_name(out.name + ".runs").exists()
    with h5py.File(out, "r") as f:
        runs = []
        f["montecarlo/runs"].visititems(lambda name, obj: runs.append(
            obj.id.get_storage_size() if isinstance(obj, h5py.Dataset) else len(obj.attrs["summary_json"])))
    per_run = sum(runs) / N
    print(f"\n{per_run / 1e6:.3f} MB per run, file {out.stat().st_size / 1e6:.3f} MB")
    assert per_run < 0.3e6                                   # issue 20: ≤ 0.3 MB per run (0.23 measured)
    assert out.stat().st_size < 0.3e6 * N + 0.25e6           # + the statistics (~0.1 MB)
    with h5py.File(out, "r") as f:
        for name in ("bet_error", "filter_sigma", "bet_nees"):
            ds = f[f"montecarlo/runs/0/{name}"]
            assert ds.dtype == np.float32 and ds.compression == "gzip" and ds.shuffle, name
        assert f["montecarlo/runs/0/t"].dtype == np.float64


def _assert_close(a, b, path=""):
    """Two statistics JSON objects: the same keys, numbers equal to rounding (1e-12)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _assert_close(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert b == pytest.approx(a, rel=1e-12, abs=1e-300), path
    else:
        assert a == b, path


def _stored_records(path: Path) -> list[dict]:
    """Every run of a Monte Carlo file, read with h5py (not through sim.montecarlo)."""
    records = []
    with h5py.File(path, "r") as f:
        for k in sorted(f["montecarlo/runs"], key=int):
            g = f[f"montecarlo/runs/{k}"]
            rec = {n: g[n][()] for n in g}
            rec |= {"k": int(k), "tracked_s": g.attrs["tracked_s"], "summary_json": g.attrs["summary_json"]}
            records.append(rec)
    return records


def test_streamed_statistics_equal_a_direct_computation_over_the_stored_runs(uninterrupted):
    """The parent folds run by run (sim.running_statistics); the file's statistics must be
    those of all its stored runs at once (sim.montecarlo.statistics), JSON and arrays."""
    out, printed = uninterrupted
    direct = statistics(_stored_records(out))
    with h5py.File(out, "r") as f:
        stored = json.loads(f["montecarlo"].attrs["statistics_json"])
        arrays = {k: f[f"montecarlo/statistics/{k}"][()] for k in f["montecarlo/statistics"]}
    _assert_close(json.loads(json.dumps(direct["json"], sort_keys=True)), stored)
    _assert_close(stored, {k: v for k, v in printed.items() if k not in ("timing", "output")})
    assert arrays.keys() == direct["arrays"].keys()
    for name, (value, _, _) in direct["arrays"].items():
        np.testing.assert_allclose(arrays[name], value, rtol=1e-12, err_msg=name)


def test_killed_worker_then_killed_command_resumes_bit_for_bit(uninterrupted, tmp_path):
    ref, _ = uninterrupted
    out = tmp_path / "mc.h5"
    proc = subprocess.Popen(command(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        wait_for(lambda: runs_done(out) >= 1, what="the first committed run")
        leaves = [p for p in psutil.Process(proc.pid).children(recursive=True)
                  if not p.children() and "resource_tracker" not in " ".join(p.cmdline())]
        assert leaves, "no dask worker process found"
        leaves[0].send_signal(signal.SIGKILL)                 # a worker dies mid-run
        wait_for(lambda: runs_done(out) >= 2, what="a second committed run")
        os.killpg(proc.pid, signal.SIGKILL)                  # then the whole command
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not out.exists() and 2 <= runs_done(out) < N + 1
    again = subprocess.run(command(out, "--json"), capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["timing"]["resumed_runs"] >= 2
    assert_identical(datasets(ref), datasets(out))
    assert list(tmp_path.glob("**/*.tmp")) == []


def test_sigterm_leaves_no_temporary_file(tmp_path):
    out = tmp_path / "mc.h5"
    proc = subprocess.Popen(command(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    wait_for(lambda: runs_done(out) >= 1, what="the first committed run")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert list(tmp_path.glob("**/*.tmp")) == [], err
    assert runs_done(out) >= 1                                   # what had finished is kept


def test_scheduler_address_gives_the_same_runs(uninterrupted, tmp_path):
    from dask.distributed import LocalCluster
    ref, _ = uninterrupted
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = tmp_path / "sched.h5"
        assert main(["montecarlo", SCENARIO, "-n", "2", "-o", str(out), "--scheduler",
                     cluster.scheduler_address, "--no-progress"]) == 0
    a, b = datasets(ref), datasets(out)
    for key in b:
        if key.startswith("montecarlo/runs/") or key.startswith("summary/"):
            assert key in a
            if isinstance(b[key], np.ndarray):
                assert np.array_equal(a[key], b[key]), key
            else:
                assert a[key] == b[key], key


def test_run_k_alone_reproduces_run_k(uninterrupted, tmp_path, capsys):
    ref, _ = uninterrupted
    with h5py.File(ref, "r") as f:
        summary = json.loads(f["montecarlo/runs/1"].attrs["summary_json"])
    assert main(["montecarlo", SCENARIO, "--run", "1", "-o", str(tmp_path / "one.h5"), "--json"]) == 0
    alone = json.loads(capsys.readouterr().out)
    assert alone["seed"] == run_seed(1, 1)
    assert alone["bet"] == summary["bet"] and alone["terms"] == summary["terms"]
    assert main(["run", SCENARIO, "--set", f"seed={run_seed(1, 1)}", "-o", str(tmp_path / "r.h5"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["bet"] == summary["bet"]


def test_statistics_of_a_consistent_gaussian_population():
    """Errors drawn from each run's own σ: σ-ratio ≈ 1 and the mean NEES inside its band
    at ~95 % of the epochs (the χ² band is two-sided 95 %)."""
    rng = np.random.default_rng(5)
    E, n = 400, 50
    records = []
    for k in range(n):
        sig = np.tile(np.array([3.0, 3.0, 3.0, 0.02, 0.02, 0.02, 1e-4, 1e-4, 1e-4]), (E, 1))
        rec = {"k": k, "seed": k, "t": np.arange(E, dtype=float), "summary_json": json.dumps({"bet": {"x": 1.0}, "filter": {"x": 2.0}}),
               "tracked_s": np.array([150.0 + k % 5, 349.0 - k % 3])}        # each run its own arc
        for name in ("bet", "filter"):
            e = sig * rng.standard_normal((E, 9))
            rec[f"{name}_error"], rec[f"{name}_sigma"] = e, sig
            rec[f"{name}_nees"] = np.sum((e / sig) ** 2, axis=1)
        records.append(rec)
    s = statistics(records)["json"]
    print("\n", s["sigma_ratio"], s["nees_in_band_fraction"])
    assert all(abs(v - 1.0) < 0.02 for v in s["sigma_ratio"].values())
    assert 0.92 <= s["nees_in_band_fraction"] <= 0.98
    assert s["bet"]["x"] == {"mean": 1.0, "p50": 1.0, "p95": 1.0}
    for key in ("arcs", "filter_arcs"):
        for arc, epochs in (("tracked", 200), ("untracked", 206)):   # arc edges vary by run
            a = s[key][arc]
            print(key, arc, a)
            assert a["epochs"] == epochs
            assert all(abs(v - 1.0) < 0.03 for v in a["sigma_ratio"].values())
            assert 0.90 <= a["nees_in_band_fraction"] <= 0.99 and abs(a["nees_mean"] - 9.0) < 0.15


def test_nees_mean_test_treats_runs_as_the_samples():
    """The arc-mean NEES test against the closed form. Each synthetic study: N = 100 runs, an
    arc of 300 epochs, NEES χ²₉ drawn either once per run (the arc's epochs share it, as the
    untracked arc's constant errors make them) or per epoch. Over 2000 studies z = (R − 9)/se
    is standard normal: sd 1 (±0.016 sampling), |z| < 1.96 in 95 %; se matches √(18/N) and
    √(18/(N·300)). The per-epoch band fraction of the shared-draw studies swings instead (sd
    well above the binomial 0.013 of independent epochs). NEES × 1.2 in the shared case:
    E z = 1.8/(√18/10·1.2) = 3.5, caught in most studies."""
    from sim.running_statistics import nees_mean_test
    rng = np.random.default_rng(17)
    N, n, studies = 100, 300, 2000
    counts = np.full(N, n)
    for shared, se_expected in ((True, math.sqrt(18.0 / N)), (False, math.sqrt(18.0 / (N * n)))):
        z, se = [], []
        for _ in range(studies):
            nees = (rng.chisquare(9, (N, 1)) * np.ones((1, n))) if shared else rng.chisquare(9, (N, n))
            r = nees_mean_test(nees.sum(axis=1), counts)
            z.append(r["nees_mean_z"]), se.append(r["nees_mean_se"])
        z, se = np.array(z), np.array(se)
        print(f"\nshared {shared}: z sd {z.std():.3f}, |z|<1.96 {np.mean(np.abs(z) < 1.96):.3f}, "
              f"se {se.mean():.4f} vs {se_expected:.4f}")
        assert abs(z.std() - 1.0) < 0.06 and 0.93 < np.mean(np.abs(z) < 1.96) < 0.97
        assert abs(se.mean() / se_expected - 1.0) < 0.03
    lo, hi = (chi2.ppf([0.025, 0.975], 9 * N) / N)
    fractions = []
    for _ in range(200):
        per_epoch = (rng.chisquare(9, (N, 1)) * np.ones((1, n))).mean(axis=0)
        fractions.append(np.mean((per_epoch >= lo) & (per_epoch <= hi)))
    print("shared-draw band fraction sd", np.std(fractions))
    assert np.std(fractions) > 0.15
    caught = np.mean([nees_mean_test((1.2 * rng.chisquare(9, N))[:, None].repeat(n, 1).sum(axis=1),
                                     counts)["nees_mean_z"] > 1.96 for _ in range(500)])
    print("NEES x 1.2 caught", caught)
    assert 0.85 < caught < 0.99


def test_running_statistics_of_runs_with_their_own_spans_and_arcs():
    """Runs of different time spans (the common grid is known only at the end), arcs of
    their own or none, summaries with None: the streamed statistics equal the direct ones."""
    from sim.running_statistics import AERO_KEYS, RunningStatistics
    rng = np.random.default_rng(11)
    records = []
    for k in range(40):
        t = np.arange(100.0 - k % 7, 400.0 + k % 5)                 # spans differ per run
        E = len(t)
        sig = np.abs(rng.normal(1.0, 0.2, (E, 9))) * np.array([3, 3, 3, .02, .02, .02, 1e-4, 1e-4, 1e-4])
        aero = {k2: float(rng.uniform(0.01, 0.1)) for k2 in (*AERO_KEYS, "cd_sigma_rel_rms", "rho_sigma_rel_rms")}
        aero |= {"samples": 50, "atmosphere": "us76", "qbar_min_pa": 500.0}
        summary = {"bet": {"x": float(rng.normal()), "y": None if k % 3 == 0 else float(k), "name": "z"},
                   "filter": {"x": float(rng.normal()), "y": float(k)}, "aero": aero,
                   "converged": k % 4 != 0, "iterations": 3 + k % 3}
        rec = {"k": k, "t": t, "summary_json": json.dumps(summary), "timing_json": json.dumps({"a_s": 0.1 * k}),
               "tracked_s": np.array([np.nan, np.nan]) if k % 9 == 4 else np.array([150.0 + k, 300.0 - k])}
        for name in ("bet", "filter"):
            e = (sig * rng.standard_normal((E, 9))).astype(np.float32)
            rec[f"{name}_error"], rec[f"{name}_sigma"] = e, sig.astype(np.float32)
            rec[f"{name}_nees"] = np.sum((e / sig) ** 2, axis=1).astype(np.float32)
        records.append(rec)
    running = RunningStatistics(AERO_KEYS)
    for rec in records:
        running.fold(rec)
    streamed, direct = running.result(), statistics(records)
    assert streamed["json"]["epochs"] == direct["json"]["epochs"] == 300      # [max t₀, min t₁] = [100, 399]
    assert streamed["json"]["converged_runs"] == 30                           # k % 4 != 0 for k < 40
    assert streamed["json"]["iterations"]["mean"] == pytest.approx(np.mean([3 + k % 3 for k in range(40)]))
    _assert_close(json.loads(json.dumps(direct["json"])), json.loads(json.dumps(streamed["json"])))
    for name, (value, _, _) in direct["arrays"].items():
        np.testing.assert_allclose(streamed["arrays"][name][0], value, rtol=1e-12, err_msg=name)
    assert running.per_run_timing() == {"a_s": round(0.1 * 39 / 2, 3)}


@pytest.mark.parametrize("args, needle", [
    (["-n", "0"], "-n 0"),
    (["-n", "-3"], "-n -3"),
    (["-n", "2", "--set", "sensors.platform_imu.no_such_key=1"], "no_such_key"),
])
def test_bad_arguments_exit_2(tmp_path, capsys, args, needle):
    out = tmp_path / "x.h5"
    assert main(["montecarlo", SCENARIO, "-o", str(out), "--no-progress", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert list(tmp_path.iterdir()) == []


def test_unreachable_scheduler_fails_fast(tmp_path, capsys):
    start = time.monotonic()
    assert main(["montecarlo", SCENARIO, "-n", "1", "-o", str(tmp_path / "x.h5"), "--scheduler",
                 "tcp://127.0.0.1:9", "--no-progress"]) == 2
    assert time.monotonic() - start < 15.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tcp://127.0.0.1:9" in err[0]


def test_results_of_another_seed_are_refused(uninterrupted, capsys):
    ref, _ = uninterrupted
    before = ref.read_bytes()
    assert main(["montecarlo", SCENARIO, "-n", str(N), "-o", str(ref), "--set", "seed=2", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another scenario" in err[0] and "--force" in err[0]
    assert ref.read_bytes() == before
