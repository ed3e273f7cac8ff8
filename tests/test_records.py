"""Data contracts round-trip through real HDF5 files, with units, and reject malformed files."""

import h5py
import numpy as np
import pytest

from estimator.errors import InputError
from estimator.h5store import atomic_h5
from estimator.records import (AcipData, PlatformData, Stations, StrapdownData, Tracking)


def _tracking(n):
    kinds = np.array(["range", "azimuth", "elevation"] * n)[:n]
    return Tracking(t=np.arange(n, dtype=float), station=np.zeros(n, int), kind=kinds,
                    value=np.linspace(1, 2, n), sigma=np.full(n, 5.0),
                    stations=Stations(name=np.array(["A"]), lat=np.array([0.6]),
                                      lon=np.array([-2.1]), alt=np.array([10.0])))


@pytest.mark.parametrize("n", [0, 7])
def test_tracking_round_trip(tmp_path, n):
    path = tmp_path / "trk.h5"
    with atomic_h5(path) as f:
        _tracking(n).to_h5(f)
    with h5py.File(path) as f:
        back = Tracking.from_h5(f)
    assert back.kind.dtype.kind == "U" and len(back.kind) == n
    np.testing.assert_array_equal(back.value, _tracking(n).value)
    assert list(back.stations.name) == ["A"]


def test_records_round_trip_with_units(tmp_path):
    rng = np.random.default_rng(0)
    n = 5
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    imu = PlatformData(unit=2, t=np.arange(n, dtype=float), v_m50=rng.normal(size=(n, 3)),
                       q_body_platform=q, valid=np.array([1, 1, 0, 1, 1], bool),
                       C_platform_m50=np.eye(3))
    acip = AcipData(t=np.arange(n) / 170.0, w_body=rng.normal(size=(n, 3)), f_body=rng.normal(size=(n, 3)))
    sd = StrapdownData(t=np.arange(n) / 50.0, w_body=rng.normal(size=(n, 3)),
                       f_body=rng.normal(size=(n, 3)), in_gap=np.zeros(n, bool), unit=np.full(n, 2))
    path = tmp_path / "all.h5"
    with atomic_h5(path) as f:
        for rec in (imu, acip, sd):
            rec.to_h5(f)
    with h5py.File(path) as f:
        assert PlatformData.units_in(f) == [2]
        back = PlatformData.from_h5(f, 2)
        np.testing.assert_array_equal(back.q_body_platform, q)
        np.testing.assert_array_equal(back.valid, imu.valid)
        np.testing.assert_array_equal(AcipData.from_h5(f).f_body, acip.f_body)
        np.testing.assert_array_equal(StrapdownData.from_h5(f).unit, sd.unit)
        without_units = []
        f.visititems(lambda name, obj: without_units.append(name)
                     if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs else None)
        assert without_units == []


def test_misshapen_dataset_is_named(tmp_path):
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("acip")
        g["t"] = np.arange(3.0)
        g["w_body"] = np.zeros((3, 2))
        g["f_body"] = np.zeros((3, 3))
    with h5py.File(path) as f, pytest.raises(InputError, match="/acip/w_body"):
        AcipData.from_h5(f)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    path = tmp_path / "x.h5"
    with pytest.raises(RuntimeError):
        with atomic_h5(path) as f:
            f["a"] = np.arange(3)
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_acip_samples_are_float32_words_held_and_stored_alike(tmp_path):
    """ACIP samples are rounded to their word when the record is made, stored as float32 and
    read back as the very numbers every path estimates from; the preprocessor's output
    (StrapdownData) stays float64."""
    rng = np.random.default_rng(1)
    n = 2000
    raw = 10.0 * rng.normal(size=(n, 3)) + 1e-9 * rng.normal(size=(n, 3))
    acip = AcipData(t=np.arange(n) / 170.0, w_body=raw, f_body=raw)
    sd = StrapdownData(t=np.arange(n) / 50.0, w_body=raw, f_body=raw, in_gap=np.zeros(n, bool),
                       unit=np.full(n, 2))
    assert np.array_equal(acip.f_body, raw.astype(np.float32).astype(float))
    assert not np.array_equal(acip.f_body, raw)                # the rounding happened
    assert np.all(np.abs(acip.w_body - raw) <= 2.0 ** -24 * np.abs(raw))   # round to nearest: half a word
    assert np.array_equal(sd.f_body, raw)
    path = tmp_path / "words.h5"
    with atomic_h5(path) as f:
        acip.to_h5(f)
        sd.to_h5(f)
    with h5py.File(path) as f:
        assert f["acip/w_body"].dtype == np.float32 and f["acip/f_body"].dtype == np.float32
        assert f["acip/t"].dtype == np.float64 and f["strapdown/f_body"].dtype == np.float64
        back_acip, back_sd = AcipData.from_h5(f), StrapdownData.from_h5(f)
    assert np.array_equal(back_acip.w_body, acip.w_body) and np.array_equal(back_acip.f_body, acip.f_body)
    assert np.array_equal(back_acip.t, acip.t) and np.array_equal(back_sd.f_body, raw)
