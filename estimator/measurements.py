"""Ground-tracking measurement models h(x): range, azimuth, elevation, range-rate.

Orekit style: one measurement kind is one model object with its value h(x), its Jacobian
∂h/∂x and its residual convention; the simulator (``sim/sensors/tracking.py``) and the
estimator call the *same* model, so adding a kind is one class plus one entry in
:data:`MODELS` and touches neither.

The state seen by a model is the vehicle's ECEF position ``r`` (m) and Earth-relative
ECEF velocity ``v`` (m/s); callers holding an inertial (M50) state convert with
``EarthFrames.m50_to_ecef`` (the chain rule for ∂(r_ecef, v_ecef)/∂(r_m50, v_m50) is the
caller's). Stations are fixed in ECEF (WGS-84 geodetic position, no plate motion).

Geometry (vectorized over samples): the line of sight d = r − r_s is rotated into the
station's local East-North-Up frame (geodetic vertical, ``enu_from_ecef_matrix``);

    range      ρ  = |d|
    azimuth    Az = atan2(e, n)              from north, clockwise (towards east), [0, 2π)
    elevation  El = atan2(u, √(e² + n²))     above the local geodetic horizontal
    range-rate ρ̇  = d·v / ρ

Not modelled: light time (the signal's ~3 ms flight: ≈ 20 m of vehicle motion along
track, mostly common to all stations), tropospheric/ionospheric refraction (elevation
bias ~ mrad at 2°), station plate motion, polar motion. The simulator leaves them out
too, so h(x) is exact for the synthetic data; real data need a refraction modifier.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimator.errors import InputError
from estimator.frames import OMEGA_EARTH_RAD_S, enu_from_ecef_matrix, geodetic_to_ecef
from estimator.records import MEASUREMENT_UNITS, Stations


@dataclass(frozen=True)
class StationGeometry:
    """Stations fixed in ECEF: position r_ecef (S, 3) m and ECEF → ENU matrices (S, 3, 3)."""

    r_ecef: np.ndarray
    C_enu_ecef: np.ndarray

    @classmethod
    def from_stations(cls, stations: Stations) -> "StationGeometry":
        lat = np.atleast_1d(np.asarray(stations.lat, float))
        lon = np.atleast_1d(np.asarray(stations.lon, float))
        alt = np.atleast_1d(np.asarray(stations.alt, float))
        if len(lat) == 0:
            return cls(np.zeros((0, 3)), np.zeros((0, 3, 3)))
        r = geodetic_to_ecef(lat, lon, alt).reshape(-1, 3)
        C = np.stack([enu_from_ecef_matrix(a, o) for a, o in zip(lat, lon)])
        return cls(r, C)


@dataclass(frozen=True)
class LineOfSight:
    """Per-sample line of sight from a station: ECEF d (N, 3), ENU d (N, 3), ECEF→ENU (N, 3, 3)."""

    d_ecef: np.ndarray
    d_enu: np.ndarray
    C_enu_ecef: np.ndarray

    @classmethod
    def of(cls, r_ecef, geometry: StationGeometry, station) -> "LineOfSight":
        r = np.atleast_2d(np.asarray(r_ecef, float))
        station = np.broadcast_to(np.asarray(station, int), (len(r),))
        d = r - geometry.r_ecef[station]
        C = geometry.C_enu_ecef[station]
        return cls(d, np.einsum("nij,nj->ni", C, d), C)


class MeasurementModel:
    """One measurement kind: ``value`` = h(x) and ``jacobian`` = ∂h/∂[r, v] (N, 6)."""

    kind: str = ""

    def value(self, los: LineOfSight, v_ecef: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def jacobian(self, los: LineOfSight, v_ecef: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def residual(self, measured, predicted) -> np.ndarray:
        """measured − predicted in the kind's natural convention."""
        return np.asarray(measured, float) - np.asarray(predicted, float)


class Range(MeasurementModel):
    kind = "range"

    def value(self, los, v_ecef):
        return np.linalg.norm(los.d_ecef, axis=-1)

    def jacobian(self, los, v_ecef):
        rho = np.linalg.norm(los.d_ecef, axis=-1, keepdims=True)
        return np.concatenate([los.d_ecef / rho, np.zeros_like(los.d_ecef)], axis=-1)


class Azimuth(MeasurementModel):
    kind = "azimuth"

    def value(self, los, v_ecef):
        e, n = los.d_enu[:, 0], los.d_enu[:, 1]
        return np.mod(np.arctan2(e, n), 2.0 * np.pi)

    def jacobian(self, los, v_ecef):
        e, n = los.d_enu[:, 0], los.d_enu[:, 1]
        h2 = e * e + n * n
        d_enu = np.stack([n / h2, -e / h2, np.zeros_like(e)], axis=-1)
        dr = np.einsum("ni,nij->nj", d_enu, los.C_enu_ecef)
        return np.concatenate([dr, np.zeros_like(dr)], axis=-1)

    def residual(self, measured, predicted):
        """Wrapped to [−π, π): an azimuth residual across north is small, not ~2π."""
        return np.mod(np.asarray(measured, float) - predicted + np.pi, 2.0 * np.pi) - np.pi


class Elevation(MeasurementModel):
    kind = "elevation"

    def value(self, los, v_ecef):
        e, n, u = los.d_enu.T
        return np.arctan2(u, np.hypot(e, n))

    def jacobian(self, los, v_ecef):
        e, n, u = los.d_enu.T
        h = np.hypot(e, n)
        rho2 = h * h + u * u
        d_enu = np.stack([-e * u / (rho2 * h), -n * u / (rho2 * h), h / rho2], axis=-1)
        dr = np.einsum("ni,nij->nj", d_enu, los.C_enu_ecef)
        return np.concatenate([dr, np.zeros_like(dr)], axis=-1)


class RangeRate(MeasurementModel):
    kind = "range_rate"

    def value(self, los, v_ecef):
        rho = np.linalg.norm(los.d_ecef, axis=-1)
        return np.einsum("ni,ni->n", los.d_ecef, np.atleast_2d(v_ecef)) / rho

    def jacobian(self, los, v_ecef):
        v = np.atleast_2d(v_ecef)
        rho = np.linalg.norm(los.d_ecef, axis=-1, keepdims=True)
        u = los.d_ecef / rho
        rdot = np.einsum("ni,ni->n", u, v)[:, None]
        return np.concatenate([(v - rdot * u) / rho, u], axis=-1)


MODELS: dict[str, MeasurementModel] = {m.kind: m for m in (Range(), Azimuth(), Elevation(), RangeRate())}
"""Every measurement kind the testbed knows, by name (the ``kind`` column of ``/tracking``)."""

if set(MODELS) != set(MEASUREMENT_UNITS):  # one list of kinds: the records and the models agree
    raise RuntimeError("estimator.records.MEASUREMENT_UNITS and estimator.measurements.MODELS disagree")


def model(kind: str) -> MeasurementModel:
    """The model of one measurement kind; InputError naming it if unknown."""
    try:
        return MODELS[str(kind)]
    except KeyError:
        raise InputError(f"tracking: unknown measurement kind {kind!r} "
                         f"(known: {', '.join(MODELS)})") from None


def predict(kind, station, r_ecef, v_ecef, geometry: StationGeometry, jacobian: bool = False):
    """h(x) for rows of mixed kinds and stations (vectorized per kind).

    kind : (N,) str; station : (N,) int index into ``geometry``; r_ecef, v_ecef : (N, 3).
    Returns values (N,) and, with ``jacobian=True``, H (N, 6) = ∂h/∂[r_ecef, v_ecef].
    """
    kind = np.asarray(kind, dtype=str)
    station = np.asarray(station, dtype=int)
    r = np.atleast_2d(np.asarray(r_ecef, float))
    v = np.atleast_2d(np.asarray(v_ecef, float))
    values = np.empty(len(kind))
    H = np.empty((len(kind), 6)) if jacobian else None
    for k in np.unique(kind):
        m = model(k)
        rows = np.flatnonzero(kind == k)
        los = LineOfSight.of(r[rows], geometry, station[rows])
        values[rows] = m.value(los, v[rows])
        if jacobian:
            H[rows] = m.jacobian(los, v[rows])
    return (values, H) if jacobian else values


def residual(kind, measured, predicted) -> np.ndarray:
    """measured − predicted per row, each kind in its own convention (azimuth wrapped)."""
    kind = np.asarray(kind, dtype=str)
    out = np.empty(len(kind))
    for k in np.unique(kind):
        rows = kind == k
        out[rows] = model(k).residual(np.asarray(measured)[rows], np.asarray(predicted)[rows])
    return out


def predict_m50(kind, station, t, r_m50, v_m50, geometry: StationGeometry, frames,
                jacobian: bool = False):
    """h(x) for an inertial state: M50 position and inertial velocity at times ``t``.

    The chain rule to the M50 state: r_e = C·r, v_e = C·v − ω×(C·r) with C = C_ECEF_M50(t)
    and ω the Earth rate (``EarthFrames.m50_to_ecef``), so
    ∂h/∂r = H_r·C − H_v·[ω×]·C and ∂h/∂v = H_v·C. Returns values (N,) and, with
    ``jacobian=True``, H (N, 6) = ∂h/∂[r_m50, v_m50].
    """
    t = np.atleast_1d(np.asarray(t, float))
    r_e, v_e = frames.m50_to_ecef(t, r_m50, v_m50)
    if not jacobian:
        return predict(kind, station, r_e, v_e, geometry)
    values, H = predict(kind, station, r_e, v_e, geometry, jacobian=True)
    C = frames.C_m50_ecef(t).inv().as_matrix()                       # ECEF ← M50, (N, 3, 3)
    W = np.array([[0.0, -OMEGA_EARTH_RAD_S, 0.0], [OMEGA_EARTH_RAD_S, 0.0, 0.0], [0.0, 0.0, 0.0]])
    H_r = np.einsum("ni,nij->nj", H[:, :3], C) - np.einsum("ni,ij,njk->nk", H[:, 3:], W, C)
    H_v = np.einsum("ni,nij->nj", H[:, 3:], C)
    return values, np.concatenate([H_r, H_v], axis=1)

