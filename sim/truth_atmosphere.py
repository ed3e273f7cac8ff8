"""The atmosphere the truth flies: JSBSim's 1976 standard atmosphere offset in temperature
(uniformly and graded from sea level) and a wind profile by altitude (``truth.atmosphere``).

JSBSim 1.3.3 (probed): ``atmosphere/delta-T`` adds a uniform temperature offset and
``atmosphere/SL-graded-delta-T`` a sea-level offset that JSBSim ramps out with altitude
(both Rankine); JSBSim rebuilds the pressure hydrostatically from the offset temperature
profile, so a 5 K uniform offset raises the density by ≈ 20 % at 70 km (the scale height
grows). The wind is written per step into ``atmosphere/wind-{north,east}-fps`` from the
altitude of the previous step (the altitude of the step about to be integrated is not
known yet: at ≤ 200 m/s of sink rate the wind is read ≤ 1.7 m low in altitude, a change
of ≤ 0.01 m/s at the profile's steepest gradient); the truth records the wind JSBSim
applied (``atmosphere/total-wind-*-fps``), so records and forces agree exactly.

Defaults (a spring atmosphere at 30–35° N, the STS-1 ground track off California):
surface +6 K graded out (midway between the January and July 30° N models of the U.S.
Standard Atmosphere Supplements, 1966: 287 K and 301 K against 288.15 K), −1 K uniform
(mesosphere within a few K of the standard, CIRA-86 April 30° N), which together put the
density 10–15 % above the 1976 standard at 60–80 km — the size of the seasonal departures
GRAM gives there; wind: a westerly subtropical jet of ≈ 32 m/s near 12 km, weak
stratospheric winds, a 15–20 m/s westerly mesospheric flow at 50–65 km turning easterly
near 80 km (CIRA-86 April zonal means, 30–40° N), held constant beyond the ends.
"""

from __future__ import annotations

from bisect import bisect_right

from pydantic import Field, field_validator

from sim.schema import StrictModel

DEFAULT_WIND = [[0.0, 2.0, 4.0], [3000.0, 3.0, 10.0], [12000.0, 5.0, 32.0], [20000.0, 0.0, 5.0],
                [30000.0, -2.0, 2.0], [50000.0, 0.0, 15.0], [65000.0, 0.0, 20.0],
                [80000.0, 0.0, -10.0], [100000.0, 0.0, 0.0]]
"""[altitude_m, north_mps, east_mps] rows of the default profile (module docstring)."""


class TruthAtmosphere(StrictModel):
    """``truth.atmosphere``: the non-standard atmosphere JSBSim flies (module docstring)."""

    delta_t_k: float = Field(-1.0, ge=-100.0, le=100.0, allow_inf_nan=False,
                             description="uniform temperature offset of the 1976 standard atmosphere, K "
                                         "(JSBSim atmosphere/delta-T)")
    graded_delta_t_k: float = Field(6.0, ge=-100.0, le=100.0, allow_inf_nan=False,
                                    description="sea-level temperature offset JSBSim grades out with "
                                                "altitude, K (atmosphere/SL-graded-delta-T)")
    wind: list[tuple[float, float, float]] = Field(
        default_factory=lambda: [tuple(r) for r in DEFAULT_WIND],
        description="[[altitude_m, north_mps, east_mps], …] by increasing altitude, interpolated "
                    "linearly in geodetic altitude, constant beyond the ends; [] for no wind")

    @field_validator("wind")
    @classmethod
    def _check_wind(cls, rows):
        import math
        for i, row in enumerate(rows):
            if not all(math.isfinite(v) for v in row):
                raise ValueError(f"row {i}: not finite")
            if abs(row[1]) > 200.0 or abs(row[2]) > 200.0:
                raise ValueError(f"row {i}: a wind above 200 m/s")
            if i and row[0] <= rows[i - 1][0]:
                raise ValueError(f"row {i}: altitude {row[0]:g} m does not increase")
        return rows


class WindProfile:
    """The wind (north, east) in m/s at a geodetic altitude: linear between the rows,
    constant beyond the ends (a scalar call per JSBSim step, bisect over plain lists)."""

    def __init__(self, rows):
        self.h = [float(r[0]) for r in rows]
        self.n = [float(r[1]) for r in rows]
        self.e = [float(r[2]) for r in rows]

    def __call__(self, h: float) -> tuple[float, float]:
        hs = self.h
        if not hs:
            return 0.0, 0.0
        i = bisect_right(hs, h)
        if i == 0:
            return self.n[0], self.e[0]
        if i == len(hs):
            return self.n[-1], self.e[-1]
        f = (h - hs[i - 1]) / (hs[i] - hs[i - 1])
        return (self.n[i - 1] + f * (self.n[i] - self.n[i - 1]),
                self.e[i - 1] + f * (self.e[i] - self.e[i - 1]))
