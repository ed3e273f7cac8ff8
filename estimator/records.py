"""Data contracts between the stages: what a user fills from real flight files.

Every record is plain numpy arrays in SI units with a time tag ``t`` (s past the run's
epoch). Quaternions are scalar-first ``[w, x, y, z]`` as on disk; ``q_a_b`` maps vectors
from frame b to frame a. Each record reads and writes its own HDF5 group (layout in
README.md); reading checks shapes and names the offending dataset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import h5py
import numpy as np

from estimator.errors import InputError
from estimator.h5store import QUATERNION_ORDER, read_array, read_attr_vector, read_group, write_array


def _check_lengths(name: str, t: np.ndarray, **arrays) -> None:
    for key, arr in arrays.items():
        if len(arr) != len(t):
            raise InputError(f"{name}: {key} has {len(arr)} samples but t has {len(t)}")


SAMPLE_WORD = np.float32
"""The word of the ACIP's samples (:class:`AcipData` rates and specific forces): a 24-bit
mantissa, 6e-8 relative — 6e-7 m/s² at 10 m/s², 3–4 orders below the package's own noise
(~mg, 0.02 °/s) and finer than any PCM word it was recorded in. The record holds its samples
rounded to it however it was made (sensor model, file, tables), so every path estimates
from the same numbers, and the file stores them as they are (float32: 12.4 → 5.7 MB on
sts1_nominal). The preprocessor's output stays float64: its rounding to float32 is
correlated from sample to sample on smooth data and integrates to 6.0 mm over the entry in
the errors-off closure (``tests/test_strapdown.py``: 2.4 mm in float64)."""


def sample_words(values) -> np.ndarray:
    """``values`` as float64 holding :data:`SAMPLE_WORD` numbers (NaN kept)."""
    return np.asarray(values, dtype=SAMPLE_WORD).astype(np.float64)


def _check_metadata(name: str, value, length: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size != length or not np.isfinite(arr).all():
        raise InputError(f"{name}: expected {length} finite value(s), got {value!r}")
    return arr


def check_time_series(name: str, record, fields: tuple[str, ...]) -> None:
    """At least 2 samples, the named arrays finite and ``t`` strictly increasing; else an
    :class:`InputError` naming the record, the field and the first bad sample."""
    t = np.asarray(record.t, float)
    if len(t) < 2:
        raise InputError(f"{name}: {len(t)} samples, need at least 2")
    for key in ("t", *fields):
        arr = np.asarray(getattr(record, key), float)
        bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"{name}: {key} is not finite at sample {i} (t = {t[i]:.4f} s)")
    if np.any(np.diff(t) <= 0.0):
        i = int(np.flatnonzero(np.diff(t) <= 0.0)[0]) + 1
        raise InputError(f"{name}: t does not increase at sample {i} (t = {t[i]:.6f} s)")


@dataclass
class PlatformData:
    """One gimballed platform's downlist (paper: "accumulated sensed velocities (expressed
    in inertial mean of 50 coordinates) and measured platform-to-body quaternions").

    t : (N,) s. v_m50 : (N, 3) m/s, accumulated sensed velocity as downlisted (actual
    platform axes labelled M50 through the nominal matrix). q_body_platform : (N, 4)
    scalar-first, platform → body. valid : (N,) bool, False where the sample was not
    received. C_platform_m50 : (3, 3) nominal M50 → platform matrix (REFSMMAT).

    Metadata a flight file carries (HDF5 attributes of ``/imu/N``; zero when absent):
    lever_arm_m : (3,) the platform's position in body axes from the CG, m.
    velocity_latency_s : the velocity sample tagged t was taken at t − velocity_latency_s
    (the attitude sample at t).
    """

    unit: int
    t: np.ndarray
    v_m50: np.ndarray
    q_body_platform: np.ndarray
    valid: np.ndarray
    C_platform_m50: np.ndarray
    lever_arm_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity_latency_s: float = 0.0

    def __post_init__(self):
        _check_lengths(f"imu {self.unit}", self.t, v_m50=self.v_m50,
                       q_body_platform=self.q_body_platform, valid=self.valid)
        self.lever_arm_m = _check_metadata(f"imu {self.unit}: lever_arm_m", self.lever_arm_m, 3)
        self.velocity_latency_s = float(_check_metadata(f"imu {self.unit}: velocity_latency_s",
                                                        self.velocity_latency_s, 1)[0])

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group(f"imu/{self.unit}")
        g.attrs["unit"] = self.unit
        write_array(g, "t", self.t, "s")
        write_array(g, "v_m50", self.v_m50, "m/s", frame="M50 (nominal platform labelling)",
                    description="accumulated sensed velocity as downlisted")
        write_array(g, "q_body_platform", self.q_body_platform, "1", order=QUATERNION_ORDER,
                    description="platform-to-body quaternion from the gimbal resolvers")
        write_array(g, "valid", self.valid.astype(bool), "1")
        write_array(g, "C_platform_m50", self.C_platform_m50, "1",
                    description="nominal M50-to-platform matrix (REFSMMAT)")
        g.attrs["lever_arm_m"] = self.lever_arm_m
        g.attrs["velocity_latency_s"] = self.velocity_latency_s
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group, unit: int) -> "PlatformData":
        key = f"imu/{unit}"
        g = read_group(parent, key)
        fname = parent.file.filename
        t = read_array(g, "t")
        valid = read_array(g, "valid", dtype=bool) if "valid" in g else np.ones(len(t), bool)
        C = read_array(g, "C_platform_m50")
        for name, arr, shape in (("t", t, "(N,)"), ("valid", valid, "(N,)")):
            if arr.ndim != 1:
                raise InputError(f"{fname}: dataset /{key}/{name} has shape {arr.shape}, expected {shape}")
        if C.shape != (3, 3):
            raise InputError(f"{fname}: dataset /{key}/C_platform_m50 has shape {C.shape}, expected (3, 3)")
        try:
            return cls(unit=unit, t=t, v_m50=read_array(g, "v_m50", (3,)),
                       q_body_platform=read_array(g, "q_body_platform", (4,)), valid=valid,
                       C_platform_m50=C, lever_arm_m=read_attr_vector(g, "lever_arm_m", 3),
                       velocity_latency_s=float(read_attr_vector(g, "velocity_latency_s", 1)[0]))
        except InputError as exc:
            text = str(exc)
            raise InputError(text if text.startswith(fname) else f"{fname}: {text}") from None

    @staticmethod
    def units_in(parent: h5py.Group) -> list[int]:
        """The IMU unit numbers present under ``/imu`` (each a group ``/imu/<positive integer>``);
        :class:`InputError` naming the file if ``/imu`` is not a group or holds anything else."""
        if "imu" not in parent:
            return []
        g = parent["imu"]
        fname = parent.file.filename
        if not isinstance(g, h5py.Group):
            raise InputError(f"{fname}: /imu is a dataset, expected a group of /imu/N unit groups")
        units = []
        for k in g.keys():
            if not (k.isdigit() and int(k) >= 1) or not isinstance(g[k], h5py.Group):
                raise InputError(f"{fname}: /imu/{k} is not an IMU unit group "
                                 f"(expected groups /imu/1, /imu/2, …)")
            units.append(int(k))
        return sorted(units)


@dataclass
class AcipData:
    """Body-mounted strapdown package: body rates (rad/s) and specific force (m/s²) at its
    location ``lever_arm_m`` (body axes from the CG, m; HDF5 attribute of ``/acip``, zero
    when absent), held and stored as :data:`SAMPLE_WORD` words. Its time tags are its own
    clock's."""

    t: np.ndarray
    w_body: np.ndarray
    f_body: np.ndarray
    lever_arm_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        _check_lengths("acip", self.t, w_body=self.w_body, f_body=self.f_body)
        self.w_body, self.f_body = sample_words(self.w_body), sample_words(self.f_body)
        self.lever_arm_m = _check_metadata("acip: lever_arm_m", self.lever_arm_m, 3)

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group("acip")
        write_array(g, "t", self.t, "s")
        write_array(g, "w_body", self.w_body.astype(SAMPLE_WORD), "rad/s", frame="body")
        write_array(g, "f_body", self.f_body.astype(SAMPLE_WORD), "m/s^2", frame="body")
        g.attrs["lever_arm_m"] = self.lever_arm_m
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "AcipData":
        g = read_group(parent, "acip")
        return cls(t=read_array(g, "t"), w_body=read_array(g, "w_body", (3,)),
                   f_body=read_array(g, "f_body", (3,)), lever_arm_m=read_attr_vector(g, "lever_arm_m", 3))


MEASUREMENT_UNITS = {"range": "m", "azimuth": "rad", "elevation": "rad", "range_rate": "m/s"}


@dataclass
class Stations:
    """Tracking stations: names and WGS-84 geodetic positions."""

    name: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray


@dataclass
class Tracking:
    """Ground tracking measurements, one row per scalar measurement.

    station : (N,) int index into ``stations``; kind : (N,) str, one of
    :data:`MEASUREMENT_UNITS`; value, sigma : (N,) in the kind's SI unit.
    """

    t: np.ndarray
    station: np.ndarray
    kind: np.ndarray
    value: np.ndarray
    sigma: np.ndarray
    stations: Stations = field(repr=False)

    def __post_init__(self):
        _check_lengths("tracking", self.t, station=self.station, kind=self.kind,
                       value=self.value, sigma=self.sigma)
        bad = sorted(set(np.unique(self.kind)) - set(MEASUREMENT_UNITS))
        if bad:
            raise InputError(f"tracking: unknown measurement kind {bad[0]!r} "
                             f"(known: {', '.join(MEASUREMENT_UNITS)})")

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group("tracking")
        write_array(g, "t", self.t, "s")
        write_array(g, "station", self.station.astype(np.int32), "1",
                    description="index into /tracking/stations")
        write_array(g, "kind", np.asarray(self.kind, dtype=str), "1",
                    description="; ".join(f"{k} [{u}]" for k, u in MEASUREMENT_UNITS.items()))
        write_array(g, "value", self.value, "SI per kind (m, rad, m/s)")
        write_array(g, "sigma", self.sigma, "SI per kind (m, rad, m/s)")
        s = g.require_group("stations")
        write_array(s, "name", np.asarray(self.stations.name, dtype=str), "1")
        write_array(s, "lat", self.stations.lat, "rad", datum="WGS-84 geodetic")
        write_array(s, "lon", self.stations.lon, "rad")
        write_array(s, "alt", self.stations.alt, "m", datum="WGS-84 ellipsoid")
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "Tracking":
        g = read_group(parent, "tracking")
        s = read_group(parent, "tracking/stations")
        stations = Stations(name=read_array(s, "name", dtype=str), lat=read_array(s, "lat"),
                            lon=read_array(s, "lon"), alt=read_array(s, "alt"))
        for name in ("lat", "lon", "alt"):
            value = getattr(stations, name)
            if value.shape != (len(stations.name),) or not np.isfinite(value).all():
                raise InputError(f"{parent.file.filename}: dataset /tracking/stations/{name} must hold one "
                                 f"finite number per station ({len(stations.name)}), has {value.tolist()}")
        return cls(t=read_array(g, "t"), station=read_array(g, "station", dtype=int),
                   kind=read_array(g, "kind", dtype=str), value=read_array(g, "value"),
                   sigma=read_array(g, "sigma"), stations=stations)


@dataclass
class StrapdownData:
    """Equivalent strapdown data (the preprocessor's output, paper eqs. 3–5).

    w_body : (N, 3) rad/s, body rate relative to the actual platform (inertial up to the
    platform drift). f_body : (N, 3) m/s², specific force in body axes. in_gap : (N,) bool,
    sample lies inside a data gap (bridged by the spline). unit : (N,) int, the IMU unit
    that fed the sample (0 where several were blended).

    Optional, what the estimator needs besides the rates (both written by the
    preprocessor): q_platform_body : (N, 4) scalar-first C_P_b, the fitted gimbal attitude
    of the body in the platform of the unit that fed the sample (the preferred unit where
    blended) — the hybrid formulation takes its initial attitude from it, the classical one
    its whole attitude; C_platform_m50 : (3, 3), the nominal M50 → platform matrix
    (REFSMMAT) of the platforms; attitude_noise_gain : (N,), the variance of q_platform_body's
    resolver error relative to one raw resolver sample's (the preprocessor's smoothing and
    interpolation response; None = 1); v_m50_label, f_m50_label : (N, 3) m/s and m/s², the
    accumulated sensed velocity as labelled (M50 through the REFSMMAT, at the CG) from the
    preprocessor's velocity spline of the unit that fed the sample, and its derivative —
    the classical formulation's inputs (:mod:`estimator.classical`).
    """

    t: np.ndarray
    w_body: np.ndarray
    f_body: np.ndarray
    in_gap: np.ndarray
    unit: np.ndarray
    q_platform_body: np.ndarray | None = None
    C_platform_m50: np.ndarray | None = None
    attitude_noise_gain: np.ndarray | None = None
    v_m50_label: np.ndarray | None = None
    f_m50_label: np.ndarray | None = None

    LABELLED = ("v_m50_label", "f_m50_label")

    def __post_init__(self):
        extra = {k: getattr(self, k) for k in ("q_platform_body", "attitude_noise_gain", *self.LABELLED)
                 if getattr(self, k) is not None}
        _check_lengths("strapdown", self.t, w_body=self.w_body, f_body=self.f_body,
                       in_gap=self.in_gap, unit=self.unit, **extra)

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group("strapdown")
        write_array(g, "t", self.t, "s")
        write_array(g, "w_body", self.w_body, "rad/s", frame="body")
        write_array(g, "f_body", self.f_body, "m/s^2", frame="body")
        write_array(g, "in_gap", self.in_gap.astype(bool), "1")
        write_array(g, "unit", self.unit.astype(np.int32), "1")
        if self.q_platform_body is not None:
            write_array(g, "q_platform_body", self.q_platform_body, "1", order=QUATERNION_ORDER,
                        description="C_P_b: body → platform of the unit that fed the sample")
        if self.attitude_noise_gain is not None:
            write_array(g, "attitude_noise_gain", self.attitude_noise_gain, "1",
                        description="variance of the resolver error in q_platform_body / one raw sample's")
        if self.C_platform_m50 is not None:
            write_array(g, "C_platform_m50", self.C_platform_m50, "1",
                        description="nominal M50-to-platform matrix (REFSMMAT)")
        if self.v_m50_label is not None:
            write_array(g, "v_m50_label", self.v_m50_label, "m/s", frame="M50 (nominal platform labelling)",
                        description="accumulated sensed velocity at the CG, spline of the unit that fed the sample")
        if self.f_m50_label is not None:
            write_array(g, "f_m50_label", self.f_m50_label, "m/s^2", frame="M50 (nominal platform labelling)",
                        description="derivative of v_m50_label")
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "StrapdownData":
        g = read_group(parent, "strapdown")
        return cls(t=read_array(g, "t"), w_body=read_array(g, "w_body", (3,)),
                   f_body=read_array(g, "f_body", (3,)), in_gap=read_array(g, "in_gap", dtype=bool),
                   unit=read_array(g, "unit", dtype=int),
                   q_platform_body=read_array(g, "q_platform_body", (4,)) if "q_platform_body" in g else None,
                   C_platform_m50=read_array(g, "C_platform_m50", (3,)) if "C_platform_m50" in g else None,
                   attitude_noise_gain=(read_array(g, "attitude_noise_gain")
                                        if "attitude_noise_gain" in g else None),
                   **{k: read_array(g, k, (3,)) for k in cls.LABELLED if k in g})


@dataclass
class InitialState:
    """The a-priori state at the first strapdown sample (e.g. the onboard navigation state
    at entry interface): t (s), r_m50 (3,) m, v_m50 (3,) m/s inertial. Its σ is an
    estimator option (``prior_position_m``, ``prior_velocity_mps``)."""

    t: float
    r_m50: np.ndarray
    v_m50: np.ndarray

    def __post_init__(self):
        self.t = float(self.t)
        self.r_m50 = np.asarray(self.r_m50, float).reshape(-1)
        self.v_m50 = np.asarray(self.v_m50, float).reshape(-1)
        for name in ("r_m50", "v_m50"):
            value = getattr(self, name)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise InputError(f"initial_state: {name} must be 3 finite numbers, got {value!r}")
        if not np.isfinite(self.t):
            raise InputError("initial_state: t is not finite")

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group("initial_state")
        write_array(g, "t", np.float64(self.t), "s")
        write_array(g, "r_m50", self.r_m50, "m", frame="M50")
        write_array(g, "v_m50", self.v_m50, "m/s", frame="M50 inertial")
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group) -> "InitialState":
        g = read_group(parent, "initial_state")
        return cls(t=float(read_array(g, "t")), r_m50=read_array(g, "r_m50"),
                   v_m50=read_array(g, "v_m50"))
