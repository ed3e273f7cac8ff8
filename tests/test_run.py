"""`bet run` and `bet figures` end to end on sts1_nominal (real JSBSim, real HDF5)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from sim.cli import main

SCENARIO = "scenarios/sts1_nominal.yaml"


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    return tmp_path_factory.mktemp("run") / "sts1.h5"


@pytest.fixture(scope="module")
def run_json(run_file):
    """`bet run --json` as a user calls it: one JSON object on stdout."""
    bet = Path(sys.executable).with_name("bet")
    proc = subprocess.run([str(bet), "run", SCENARIO, "-o", str(run_file), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_json_summary_has_the_contract_keys_and_sane_values(run_json):
    assert run_json["scenario"] == "sts1_nominal"
    assert isinstance(run_json["seed"], int)
    s = run_json["strapdown"]
    for key in ("rate_rms_dps", "rate_max_dps", "accel_rms_mg", "accel_max_mg"):
        assert math.isfinite(s[key]) and s[key] > 0.0, key
    # Table 1 errors, interpolating splines: the paper's ~0.01 deg/s and ~1 mg level (measured
    # 0.0114 °/s, 0.87 mg rms; 0.033 °/s, 3.5 mg max); below half of it the sensors would
    # not be erring as Table 1 says
    assert 0.006 < s["rate_rms_dps"] < 0.02
    assert 0.45 < s["accel_rms_mg"] < 1.5
    assert s["rate_max_dps"] < 0.065 and s["accel_max_mg"] < 7.0
    assert s["rate_max_dps"] >= s["rate_rms_dps"] and s["accel_max_mg"] >= s["accel_rms_mg"]


def test_json_summary_gives_the_time_of_each_maximum(run_json, run_file):
    """rate_max_t_s / accel_max_t_s: where the largest 3-axis error sits, checked against the
    errors recomputed from the file with the truth linearly interpolated (exact for the
    rates: JSBSim integrates them by rectangular Euler, so they are piecewise linear)."""
    import numpy as np
    s = run_json["strapdown"]
    with h5py.File(run_file, "r") as f:
        t = f["strapdown/t"][()]
        w, fb = f["strapdown/w_body"][()], f["strapdown/f_body"][()]
        tt, tw, tf = f["truth/t"][()], f["truth/w_body"][()], f["truth/f_body"][()]
    lerp = lambda y: np.stack([np.interp(t, tt, y[:, i]) for i in range(3)], axis=1)
    ew = np.degrees(np.linalg.norm(w - lerp(tw), axis=1))
    ef = np.linalg.norm(fb - lerp(tf), axis=1) / 9.80665e-3
    for key, err in (("rate", ew), ("accel", ef)):
        at = s[f"{key}_max_t_s"]
        assert t[0] <= at <= t[-1], key
        k = int(np.argmin(np.abs(t - at)))
        assert abs(t[k] - at) < 1e-9, key                      # a strapdown time tag
        assert err[k] >= 0.98 * err.max(), key
        assert s[f"{key}_max_{'dps' if key == 'rate' else 'mg'}"] == pytest.approx(err.max(), rel=0.02), key
    # the trimmed start (issue 10): the rate maximum is no longer the first samples' transient
    print(f"rate max {s['rate_max_dps']:.4f} °/s at {s['rate_max_t_s']:.2f} s, "
          f"accel max {s['accel_max_mg']:.3f} mg at {s['accel_max_t_s']:.2f} s")
    assert s["rate_max_t_s"] > t[0] + 10.0


BET_KEYS = ("pos_rms_m", "pos_max_m", "vel_rms_mps", "vel_max_mps", "att_rms_deg", "att_max_deg",
            "tracked_pos_rms_m", "tracked_vel_rms_mps", "tracked_att_rms_deg", "within_3sigma_fraction")


def test_json_summary_has_the_estimator_contract_keys(run_json):
    assert run_json["formulation"] == "hybrid"
    for block in ("bet", "filter"):
        for key in BET_KEYS:
            value = run_json[block][key]
            assert isinstance(value, float) and math.isfinite(value) and value >= 0.0, (block, key)
        assert run_json[block]["pos_max_m"] >= run_json[block]["pos_rms_m"]
        assert 0.0 <= run_json[block]["within_3sigma_fraction"] <= 1.0
    assert run_json["timing"]["estimate_s"] > 0.0
    assert run_json["converged"] is True


def test_results_file_holds_every_stage_with_units(run_json, run_file):
    with h5py.File(run_file, "r") as f:
        for group in ("truth", "imu/1", "imu/2", "imu/3", "acip", "tracking", "strapdown",
                      "preprocess", "sensor_errors", "initial_state", "estimate/hybrid"):
            assert group in f, group
        assert f.attrs["epoch_utc"] == "1981-04-14T17:42:30"
        assert "truth:" in f.attrs["scenario_yaml"]
        assert json.loads(f.attrs["summary_json"])["strapdown"] == run_json["strapdown"]
        missing = []
        f.visititems(lambda name, obj: missing.append(name)
                     if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs else None)
        assert missing == []


def test_figures_are_written(run_json, run_file, tmp_path):
    assert main(["figures", str(run_file), "-o", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == sorted([f"fig{i}.png" for i in range(3, 9)] + ["bet_errors_hybrid.png", "residuals_hybrid.png",
                            "aero_coefficients_hybrid.png", "aero_errors_hybrid.png", "aero_density_hybrid.png"])
    assert all(p.stat().st_size > 10_000 for p in tmp_path.glob("*.png"))


def test_bad_override_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "bad.h5"
    assert main(["run", SCENARIO, "--set", "truth.step_s=-0.01", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "truth.step_s" in err[0] and SCENARIO in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_results_file_stores_vectors_one_column_per_chunk_losslessly(run_json, run_file, sts1_truth, tmp_path):
    """Issue 20: narrow time series (N, 3) / (N, 4) are chunked a column at a time; read
    back they are the flown truth bit for bit (the session's own JSBSim flight), and the
    file holds them in less than whole-row chunks would (measured 0.85–0.91×)."""
    _, truth = sts1_truth
    with h5py.File(run_file, "r") as f, h5py.File(tmp_path / "rows.h5", "w") as rows:
        for name in ("r_m50", "v_m50", "q_m50_body", "w_body", "f_body"):
            ds = f[f"truth/{name}"]
            assert ds.chunks[1:] == (1,) and ds.compression == "gzip" and ds.shuffle, name
            data = ds[()]
            assert data.dtype == np.float64 and np.array_equal(data, getattr(truth, name)), name
            whole = rows.create_dataset(name, data=data, chunks=(ds.chunks[0] // ds.shape[1], ds.shape[1]),
                                        compression="gzip", compression_opts=4, shuffle=True)
            ratio = ds.id.get_storage_size() / whole.id.get_storage_size()
            print(f"\n{name}: column chunks / whole-row chunks {ratio:.3f}")
            assert ratio < 0.95, name
