"""Ground radar tracking: geometry against pymap3d, mask, blackout, noise/bias/outliers,
determinism, bad input, and the measurement Jacobians (issue 3 item 3)."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest
from pydantic import ValidationError

from estimator.frames import WGS84, EarthFrames, geodetic_to_ecef
from estimator.measurements import MODELS, StationGeometry, predict, residual
from sim.sensors import SensorSettings
from sim.sensors.tracking import EFFECTS_OFF, Station, TrackingSettings, simulate
from sim.truth import Truth

EPOCH = "1981-04-14T17:42:30"
STATIONS = [
    Station(name="VAFB", latitude_deg=34.74, longitude_deg=-120.57, altitude_m=100.0),
    Station(name="PMUGU", latitude_deg=34.12, longitude_deg=-119.12, altitude_m=10.0, range_bias_m=5.0),
    Station(name="EAFB", latitude_deg=34.96, longitude_deg=-117.91, altitude_m=700.0),
]
QUIET = dict(range_sigma_m=0.0, angle_sigma_mrad=0.0, range_rate_sigma_m_s=0.0, range_bias_sigma_m=0.0)


def run(*args):
    """simulate() with the error dict's (value, units) pairs reduced to values."""
    data, err = simulate(*args)
    return data, {k: v[0] for k, v in err.items()}


def path_ecef(t):
    """An entry-like pass over the California coast, WGS-84 geodetic → ECEF."""
    s = t / 900.0
    lat = np.radians(25.0 + 10.0 * s)
    lon = np.radians(-135.0 + 17.0 * s)
    alt = 90e3 - 70e3 * s
    return geodetic_to_ecef(lat, lon, alt)


def velocity_ecef(t, h=1e-3):
    return (path_ecef(t + h) - path_ecef(t - h)) / (2 * h)


@pytest.fixture(scope="module")
def frames():
    return EarthFrames(EPOCH)


@pytest.fixture(scope="module")
def truth(frames):
    return pass_truth(frames)


def pass_truth(frames, rate_hz: float = 120.0) -> Truth:
    """The analytic pass as a Truth record sampled at ``rate_hz`` over 900 s."""
    t = np.arange(round(900 * rate_hz) + 1) / rate_hz
    r_m50, v_m50 = frames.ecef_to_m50(t, path_ecef(t), velocity_ecef(t))
    n = len(t)
    z1 = np.zeros(n)
    return Truth(t=t, r_m50=r_m50, v_m50=v_m50, q_m50_body=np.tile([1.0, 0, 0, 0], (n, 1)),
                 w_body=np.zeros((n, 3)), f_body=np.zeros((n, 3)), lat=z1, lon=z1, alt=z1,
                 mach=z1, qbar=z1, alpha=z1, beta=z1, bank=z1)


def settings(**kw):
    base = dict(stations=STATIONS, kinds=["range", "azimuth", "elevation", "range_rate"],
                start_s=450.0, sample_rate_hz=1.0, elevation_mask_deg=2.0, **EFFECTS_OFF)
    return TrackingSettings(**{**base, **kw})


def reference_aer(tr, st):
    """Independent geometry: pymap3d.ecef2aer from the analytic ECEF path."""
    r = path_ecef(tr.t)
    lat, lon, alt = np.radians(st.latitude_deg), np.radians(st.longitude_deg), st.altitude_m
    az, el, rng = pymap3d.ecef2aer(r[:, 0], r[:, 1], r[:, 2], lat, lon, alt, ell=WGS84, deg=False)
    h = 1e-3
    rp, rm = path_ecef(tr.t + h), path_ecef(tr.t - h)
    rate = (pymap3d.ecef2aer(*rp.T, lat, lon, alt, ell=WGS84, deg=False)[2]
            - pymap3d.ecef2aer(*rm.T, lat, lon, alt, ell=WGS84, deg=False)[2]) / (2 * h)
    return {"azimuth": np.asarray(az), "elevation": np.asarray(el), "range": np.asarray(rng),
            "range_rate": np.asarray(rate)}


@pytest.mark.parametrize("start_s, rate_hz", [(450.0, 1.0), (450.0037, 7.0)])  # on / off the truth steps
def test_noise_off_equals_independent_geometry(truth, frames, start_s, rate_hz):
    s = settings(**QUIET, start_s=start_s, sample_rate_hz=rate_hz)
    tr, err = run(s, truth, frames, np.random.SeedSequence(1))
    assert len(tr.t) > 1000
    tol = {"range": 1e-3, "azimuth": 1e-9, "elevation": 1e-9, "range_rate": 1e-5}
    checked = 0
    for i, st in enumerate(s.stations):
        for kind, atol in tol.items():
            rows = (tr.station == i) & (tr.kind == kind)
            if not rows.any():
                continue
            sub = type(tr)(t=tr.t[rows], station=tr.station[rows], kind=tr.kind[rows],
                           value=tr.value[rows], sigma=tr.sigma[rows], stations=tr.stations)
            ref = reference_aer(sub, st)[kind]
            expected = ref + st.bias(kind)
            diff = residual(sub.kind, sub.value, expected)
            assert np.max(np.abs(diff)) <= atol, (st.name, kind, np.max(np.abs(diff)))
            checked += rows.sum()
    assert checked == len(tr.t)
    assert np.all((tr.value[tr.kind == "azimuth"] >= 0) & (tr.value[tr.kind == "azimuth"] < 2 * np.pi))


def test_elevation_mask_blackout_and_ordering(truth, frames):
    s = settings(**QUIET)
    tr, _ = run(s, truth, frames, np.random.SeedSequence(1))
    assert tr.t.min() >= 450.0 and tr.t.max() <= 900.0
    assert np.allclose(tr.t, np.round(tr.t))                           # 1 Hz clock from start_s
    assert np.all(np.diff(tr.t) >= 0)
    for i, st in enumerate(s.stations):
        times = np.unique(tr.t[tr.station == i])
        el = reference_aer(type(tr)(t=times, station=np.zeros(len(times), int), kind=np.full(len(times), "range"),
                                    value=times, sigma=times, stations=tr.stations), st)["elevation"]
        assert np.all(el >= np.radians(2.0) - 1e-12), st.name
        # and every second above the mask from start_s on is there
        all_t = np.arange(450.0, 900.0 + 0.5, 1.0)
        el_all = reference_aer(type(tr)(t=all_t, station=np.zeros(len(all_t), int), kind=np.full(len(all_t), "range"),
                                        value=all_t, sigma=all_t, stations=tr.stations), st)["elevation"]
        assert np.array_equal(times, all_t[el_all >= np.radians(2.0)]), st.name
        assert (el_all < np.radians(2.0)).any(), "the test geometry must exercise the mask"
    # four kinds per visible (time, station)
    assert len(tr.t) % 4 == 0 and np.array_equal(tr.kind[:4], ["range", "azimuth", "elevation", "range_rate"])


def test_noise_bias_and_outliers_statistics(truth, frames):
    s = settings(sample_rate_hz=10.0, outlier_fraction=0.02, range_bias_sigma_m=0.0)
    tr, err = run(s, truth, frames, np.random.SeedSequence(5))
    quiet, _ = run(s.model_copy(update={**QUIET, "outlier_fraction": 0.0}), truth, frames,
                        np.random.SeedSequence(5))
    e = residual(tr.kind, tr.value, quiet.value)              # noise + outliers (both carry the bias)
    k_idx = np.searchsorted(err["kinds"], tr.kind, sorter=np.argsort(err["kinds"]))
    k_idx = np.argsort(err["kinds"])[k_idx]
    row_bias = err["station_bias"][tr.station, k_idx]
    assert np.allclose(e, err["error"] - row_bias, rtol=0, atol=1e-9)
    good = ~err["outlier"]
    for kind, sigma in (("range", 5.0), ("azimuth", 1e-4), ("elevation", 1e-4), ("range_rate", 0.01)):
        rows = good & (tr.kind == kind)
        assert np.all(tr.sigma[tr.kind == kind] == sigma)
        assert abs(e[rows].std() / sigma - 1) < 0.05, (kind, e[rows].std())
        assert abs(e[rows].mean()) < 4 * sigma / np.sqrt(rows.sum())
    frac = err["outlier"].mean()
    n = len(tr.t)
    assert abs(frac - 0.02) < 4 * np.sqrt(0.02 * 0.98 / n)
    big = np.abs(e[err["outlier"] & (tr.kind == "range")]) > 3 * 5.0
    assert big.mean() > 0.8                                            # outliers are gross


def test_station_bias_recovered(truth, frames):
    s = settings(**QUIET)
    unbiased = settings(**QUIET, stations=[st.model_copy(update={"range_bias_m": 0.0}) for st in STATIONS])
    a, ea = run(s, truth, frames, np.random.SeedSequence(1))
    b, _ = run(unbiased, truth, frames, np.random.SeedSequence(1))
    d = a.value - b.value
    rng_rows = a.kind == "range"
    assert np.allclose(d[rng_rows & (a.station == 1)], 5.0, atol=1e-9)
    assert np.all(d[~(rng_rows & (a.station == 1))] == 0.0)
    assert ea["station_bias"][1, 0] == 5.0


def test_range_biases_drawn_per_run_and_station(truth, frames):
    """Each station's range bias = its fixed offset + N(0, σ²) with its own σ (the section's
    or the station's override), from a stream of its own: the noise draws do not change,
    the sample over seeds has the stated σ (χ² band), and the error record carries it."""
    stations = [STATIONS[0], STATIONS[1], STATIONS[2].model_copy(update={"range_bias_sigma_m": 20.0})]
    s = settings(stations=stations, range_bias_sigma_m=3.0, range_sigma_m=0.0, angle_sigma_mrad=0.0,
                 range_rate_sigma_m_s=0.0)
    none = settings(stations=STATIONS, **QUIET)            # no override: nothing drawn
    quiet, _ = run(none, truth, frames, np.random.SeedSequence(0))
    draws = []
    for seed in range(60):
        tr, err = run(s, truth, frames, np.random.SeedSequence(seed))
        d = tr.value - quiet.value
        rows = tr.kind == "range"
        fixed = np.array([0.0, 5.0, 0.0])                    # quiet carries the fixed offsets
        for i in range(3):
            assert np.allclose(d[rows & (tr.station == i)], err["range_bias_m"][i] - fixed[i], atol=1e-6)
        assert np.all(d[~rows] == 0.0)                       # the other kinds are untouched
        draws.append(err["range_bias_m"] - fixed)
    draws = np.array(draws)
    from scipy.stats import chi2
    lo, hi = chi2.ppf([0.001, 0.999], 60) / 60
    for i, sigma in enumerate((3.0, 3.0, 20.0)):
        ratio = np.mean(draws[:, i] ** 2) / sigma ** 2
        assert lo < ratio < hi, (i, ratio)
    # the noise stream is the same with and without the biases drawn
    a, _ = run(settings(stations=stations, range_bias_sigma_m=3.0), truth, frames, np.random.SeedSequence(9))
    b, _ = run(settings(stations=stations, range_bias_sigma_m=0.0), truth, frames, np.random.SeedSequence(9))
    assert np.array_equal(a.value[a.kind != "range"], b.value[b.kind != "range"])


def test_same_seed_identical(truth, frames):
    s = settings(outlier_fraction=0.01)
    a, _ = run(s, truth, frames, np.random.SeedSequence(9))
    b, _ = run(s, truth, frames, np.random.SeedSequence(9))
    c, _ = run(s, truth, frames, np.random.SeedSequence(10))
    assert np.array_equal(a.value, b.value) and np.array_equal(a.t, b.t)
    assert not np.array_equal(a.value, c.value)


def test_default_settings_track_nothing(truth, frames):
    tr, _ = run(TrackingSettings(), truth, frames, np.random.SeedSequence(1))
    assert len(tr.t) == 0 and len(tr.stations.name) == 0


def test_jacobians_match_finite_differences():
    geom = StationGeometry.from_stations(settings().stations_record())
    rng = np.random.default_rng(0)
    st = np.array([0, 1, 2, 0])
    r = geom.r_ecef[st] + rng.normal(0, 2e5, (4, 3)) + np.array([0, 0, 1e5])
    v = rng.normal(0, 3e3, (4, 3))
    for kind in MODELS:
        kinds = np.full(4, kind)
        _, H = predict(kinds, st, r, v, geom, jacobian=True)
        x = np.concatenate([r, v], axis=1)
        num = np.empty_like(H)
        for j in range(6):
            step = 1.0 if j < 3 else 1e-3
            xp, xm = x.copy(), x.copy()
            xp[:, j] += step
            xm[:, j] -= step
            hp = predict(kinds, st, xp[:, :3], xp[:, 3:], geom)
            hm = predict(kinds, st, xm[:, :3], xm[:, 3:], geom)
            num[:, j] = residual(kinds, hp, hm) / (2 * step)
        scale = np.max(np.abs(H))
        assert np.allclose(H, num, rtol=1e-5, atol=1e-9 * scale), kind


def test_azimuth_residual_wraps():
    assert residual(["azimuth"], [0.001], [2 * np.pi - 0.001])[0] == pytest.approx(0.002)
    assert residual(["range"], [10.0], [4.0])[0] == 6.0


def test_bad_input_names_the_field():
    with pytest.raises(ValidationError, match="range_sigma_m"):
        TrackingSettings(range_sigma_m=-1.0)
    with pytest.raises(ValidationError, match="stations.0.height_m"):
        SensorSettings.model_validate({"tracking": {"stations": [
            {"name": "X", "latitude_deg": 0.0, "longitude_deg": 0.0, "height_m": 3.0}]}})
    with pytest.raises(ValidationError, match="stations.0.latitude_deg"):
        SensorSettings.model_validate({"tracking": {"stations": [
            {"name": "X", "latitude_deg": 95.0, "longitude_deg": 0.0}]}})
    with pytest.raises(ValidationError, match="kinds"):
        TrackingSettings(kinds=["range", "doppler"])
    with pytest.raises(ValidationError, match="stations"):
        TrackingSettings(stations=[STATIONS[0], STATIONS[0]])
    with pytest.raises(ValidationError, match="outlier_fraction"):
        TrackingSettings(outlier_fraction=1.5)


def test_stop_time_and_max_range(truth, frames):
    tr, _ = run(settings(**QUIET, stop_s=700.0, max_range_m=400e3), truth, frames, np.random.SeedSequence(1))
    assert len(tr.t) > 0 and tr.t.max() <= 700.0
    assert np.all(tr.value[tr.kind == "range"] <= 400e3)
    full, _ = run(settings(**QUIET, stop_s=700.0), truth, frames, np.random.SeedSequence(1))
    assert np.any(full.value[full.kind == "range"] > 400e3)


def test_sts1_nominal_radars(sts1_truth):
    """The scenario's three C-band radars over the real JSBSim entry."""
    from sim.sensors import seeds

    scenario, truth = sts1_truth
    s = scenario.sensors.tracking
    frames = EarthFrames(scenario.epoch_utc, scenario.dut1_s)
    assert len(s.stations) == 3 and s.range_sigma_m == 5.0 and s.angle_sigma_mrad == 0.1
    assert [st.range_bias_m for st in s.stations] == [0.0, 0.0, 0.0] and s.range_bias_sigma_m == 5.0
    tr, err = run(s, truth, frames, seeds(scenario.seed)["tracking"])
    t_half = 0.5 * (truth.t[0] + truth.t[-1])
    assert tr.t.min() >= t_half                                        # blackout: first half untracked
    assert set(np.unique(tr.station)) == {0, 1, 2}                     # every radar sees the vehicle
    seconds = np.arange(np.ceil(s.start_s), truth.t[-1])
    covered = np.isin(seconds, tr.t).mean()
    assert covered > 0.9, covered                                      # the tracked arc is continuous
    # noise off: the radar sees the truth geometry (pymap3d from the truth ECEF position)
    quiet, _ = run(s.model_copy(update={**QUIET, **EFFECTS_OFF, "stations": [
        st.model_copy(update={"range_bias_m": 0.0}) for st in s.stations]}), truth, frames,
        np.random.SeedSequence(0))
    idx = np.searchsorted(truth.t, quiet.t)
    assert np.allclose(truth.t[idx], quiet.t, atol=1e-9)
    r = frames.m50_to_ecef(quiet.t, truth.r_m50[idx])
    rec = quiet.stations
    az, el, rng = pymap3d.ecef2aer(r[:, 0], r[:, 1], r[:, 2], rec.lat[quiet.station], rec.lon[quiet.station],
                                   rec.alt[quiet.station], ell=WGS84, deg=False)
    ref = {"range": rng, "azimuth": az, "elevation": el}
    for kind, atol in (("range", 1e-3), ("azimuth", 1e-9), ("elevation", 1e-9)):
        rows = quiet.kind == kind
        assert np.max(np.abs(residual(quiet.kind[rows], quiet.value[rows], np.asarray(ref[kind])[rows]))) <= atol
    assert np.all(np.asarray(el) >= np.radians(s.elevation_mask_deg) - 1e-12)
