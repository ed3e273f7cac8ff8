"""Atmosphere sources for the air data: density, pressure, temperature, speed of sound and
wind (north, east) at a geodetic altitude and time, each with its stated 1σ.

- ``standard``: the U.S. Standard Atmosphere 1976 of the ``fluids`` library
  (``fluids.atmosphere.ATMOSPHERE_1976``, maintained, 0–1000 km with the 1976 thermosphere
  above 86 km). Chosen over ``ambiance``, which stops at 81 km below the entry interface
  (122 km), and over NRLMSISE-00 (``fluids`` has it too), which needs the date, place and
  solar indices and is the model of the upper layers, not of the 1976 standard an analyst
  starts from. No wind. Evaluated once on a 50 m grid from −500 m to 200 km, then
  interpolated (T linear, p and ρ log-linear: ≤ 1e-6 relative between nodes), held
  constant beyond (a diverged BET still gets numbers, not an error).
- ``profile``: a CSV of ``altitude_m, temperature_k, pressure_pa, density_kg_m3,
  wind_north_mps, wind_east_mps`` (a rawinsonde or a post-flight analysis): altitudes
  strictly increasing, spacing at most :data:`MAX_PROFILE_GAP_M`, every value finite and
  T, p, ρ positive; interpolated like ``standard``; refused (one line) outside its span.
- ``truth``: the atmosphere the simulation flew (``/truth``: rho, pressure, temperature,
  sound_speed, wind_ned), interpolated in time — for checks; σ = 0.

The stated σ (``AtmosphereSigma``: density relative, temperature, wind per horizontal
axis, each a table by altitude) is what an analyst assigns to the source; the errors are
taken independent between the four.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimator.errors import InputError

GAMMA_AIR = 1.4
R_AIR = 287.05287
"""J/(kg·K): R*/M0 of the 1976 standard (8314.32 / 28.9644)."""
MAX_PROFILE_GAP_M = 2000.0
PROFILE_COLUMNS = ("altitude_m", "temperature_k", "pressure_pa", "density_kg_m3", "wind_north_mps", "wind_east_mps")
GRID_STEP_M = 50.0
GRID_TOP_M = 200_000.0


@dataclass
class AtmosphereSample:
    """The atmosphere at E points: rho (kg/m³), pressure (Pa), temperature (K), sound_speed
    (m/s), wind_ne (E, 2) m/s north and east."""

    rho: np.ndarray
    pressure: np.ndarray
    temperature: np.ndarray
    sound_speed: np.ndarray
    wind_ne: np.ndarray


@dataclass
class AtmosphereSigma:
    """Stated 1σ by altitude: rows ``[altitude_m, σ]`` of each (linear, constant beyond)."""

    density_rel: list
    temperature_k: list
    wind_mps: list

    @staticmethod
    def _at(rows, alt):
        rows = np.asarray(rows, float).reshape(-1, 2)
        if len(rows) == 0:
            return np.zeros_like(np.asarray(alt, float))
        return np.interp(alt, rows[:, 0], rows[:, 1])

    def at(self, alt) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(σ_ρ/ρ, σ_T K, σ_wind m/s per axis) at the altitudes."""
        return self._at(self.density_rel, alt), self._at(self.temperature_k, alt), self._at(self.wind_mps, alt)


ZERO_SIGMA = AtmosphereSigma([], [], [])


class _Tabulated:
    """An atmosphere tabulated by altitude (T, wind linear; p, ρ log-linear)."""

    def __init__(self, name, h, T, p, rho, wn, we, sigma: AtmosphereSigma, where: str, strict: bool):
        self.name, self.sigma, self.where, self.strict = name, sigma, where, strict
        self.h, self.T, self.lp, self.lr, self.wn, self.we = h, T, np.log(p), np.log(rho), wn, we

    def __call__(self, t, alt) -> AtmosphereSample:
        alt = np.asarray(alt, float)
        lo, hi = self.h[0], self.h[-1]
        outside = (alt < lo - 1e-6) | (alt > hi + 1e-6)
        if self.strict and np.any(outside):
            a = alt[outside]
            raise InputError(f"{self.where}: covers {lo:g}–{hi:g} m, the trajectory reaches "
                             f"{a.min():.0f}–{a.max():.0f} m outside it")
        T = np.interp(alt, self.h, self.T)
        return AtmosphereSample(rho=np.exp(np.interp(alt, self.h, self.lr)),
                                pressure=np.exp(np.interp(alt, self.h, self.lp)), temperature=T,
                                sound_speed=np.sqrt(GAMMA_AIR * R_AIR * T),
                                wind_ne=np.stack([np.interp(alt, self.h, self.wn),
                                                  np.interp(alt, self.h, self.we)], axis=-1))


def standard(sigma: AtmosphereSigma) -> _Tabulated:
    """The 1976 standard atmosphere (fluids.ATMOSPHERE_1976) from −500 m to 200 km."""
    from fluids.atmosphere import ATMOSPHERE_1976
    h = np.arange(-500.0, GRID_TOP_M + GRID_STEP_M / 2, GRID_STEP_M)
    states = [ATMOSPHERE_1976(float(z)) for z in h]
    T = np.array([s.T for s in states])
    p = np.array([s.P for s in states])
    rho = np.array([s.rho for s in states])
    zero = np.zeros_like(h)
    return _Tabulated("standard", h, T, p, rho, zero, zero, sigma, "atmosphere standard (fluids ATMOSPHERE_1976)",
                      strict=False)


def profile(path: str | Path, sigma: AtmosphereSigma) -> _Tabulated:
    """A profile CSV (module docstring); :class:`InputError` naming the file and row."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(row for row in fh if row.strip() and not row.lstrip().startswith("#"))
            header = next(reader, None)
            rows = list(reader)
    except FileNotFoundError:
        raise InputError(f"{path}: no such atmosphere profile") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the atmosphere profile ({exc.__class__.__name__})") from None
    if header is None or [c.strip() for c in header] != list(PROFILE_COLUMNS):
        raise InputError(f"{path}: header: expected the columns {','.join(PROFILE_COLUMNS)}")
    if len(rows) < 2:
        raise InputError(f"{path}: at least two rows of data are needed")
    data = np.empty((len(rows), len(PROFILE_COLUMNS)))
    for i, row in enumerate(rows):
        line = i + 2
        if len(row) != len(PROFILE_COLUMNS):
            raise InputError(f"{path}: row {line}: {len(row)} values, expected {len(PROFILE_COLUMNS)}")
        for j, text in enumerate(row):
            try:
                value = float(text)
            except ValueError:
                raise InputError(f"{path}: row {line}: {PROFILE_COLUMNS[j]} {text.strip()!r} is not a number") from None
            if not math.isfinite(value):
                raise InputError(f"{path}: row {line}: {PROFILE_COLUMNS[j]} is not finite")
            if 1 <= j <= 3 and value <= 0.0:
                raise InputError(f"{path}: row {line}: {PROFILE_COLUMNS[j]} must be positive")
            data[i, j] = value
        if i and data[i, 0] <= data[i - 1, 0]:
            raise InputError(f"{path}: row {line}: altitude_m {data[i, 0]:g} does not increase "
                             f"(previous row {data[i - 1, 0]:g})")
        if i and data[i, 0] - data[i - 1, 0] > MAX_PROFILE_GAP_M:
            raise InputError(f"{path}: row {line}: a gap in altitude coverage, {data[i - 1, 0]:g}–{data[i, 0]:g} m "
                             f"(at most {MAX_PROFILE_GAP_M:g} m between rows)")
    h, T, p, rho, wn, we = data.T
    return _Tabulated("profile", h, T, p, rho, wn, we, sigma, f"{path}", strict=True)


class TruthAtmosphere:
    """The atmosphere recorded in ``/truth`` (rho, pressure, temperature, sound_speed,
    wind_ned on the truth's time tags), interpolated in time; σ = 0."""

    name = "truth"
    sigma = ZERO_SIGMA

    def __init__(self, t, rho, pressure, temperature, sound_speed, wind_ned):
        self.t = np.asarray(t, float)
        self.values = (rho, pressure, temperature, sound_speed, wind_ned[:, 0], wind_ned[:, 1])

    def __call__(self, t, alt) -> AtmosphereSample:
        t = np.asarray(t, float)
        if t.min() < self.t[0] - 1e-9 or t.max() > self.t[-1] + 1e-9:
            raise InputError(f"atmosphere truth: /truth spans {self.t[0]:.2f}–{self.t[-1]:.2f} s, "
                             f"the trajectory {t.min():.2f}–{t.max():.2f} s")
        rho, p, T, a, wn, we = (np.interp(t, self.t, v) for v in self.values)
        return AtmosphereSample(rho, p, T, a, np.stack([wn, we], axis=-1))

    @classmethod
    def from_h5(cls, parent) -> "TruthAtmosphere":
        from estimator.h5store import read_array, read_group
        g = read_group(parent, "truth")
        names = ("rho", "pressure", "temperature", "sound_speed")
        missing = [n for n in (*names, "wind_ned") if n not in g]
        if missing:
            raise InputError(f"{parent.file.filename}: /truth has no {missing[0]} (a truth file from before "
                             f"issue 19: fly it again with bet truth)")
        return cls(read_array(g, "t"), *(read_array(g, n) for n in names), read_array(g, "wind_ned", (3,)))


def source(spec: str, sigma: AtmosphereSigma, h5file=None):
    """``standard``, ``truth`` (needs the open results file) or a profile CSV path."""
    if spec == "standard":
        return standard(sigma)
    if spec == "truth":
        if h5file is None or "truth" not in h5file:
            raise InputError("--atmosphere truth: the file has no /truth group")
        return TruthAtmosphere.from_h5(h5file)
    return profile(spec, sigma)
