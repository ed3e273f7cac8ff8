"""Station parameters as filter states (Orekit's ParameterDrivers): estimated or considered.

Per station, in this order (:data:`NAMES`), each a constant with a zero-mean prior of the
σ the scenario states (never a drawn value):

    survey_e, survey_n, survey_u   true − surveyed station position, ENU (m)
    clock                          station clock − true time (s): a row tagged t was taken
                                   at t − δt, so h(t − δt) ≈ h(t) − ḣ·δt
    azimuth_bias, elevation_bias   constant angle offsets (rad)
    troposphere_range,             relative error of the closed-form range and elevation
    troposphere_elevation          corrections (``estimator.troposphere``), 1 = 100 %
    clock_drift                    station clock rate (s/s): the clock reads δt + ḋ·(t − t_c),
                                   t_c the first tracking row (the radar clock's epoch), so
                                   h ≈ h(t) − ḣ·ḋ·(t − t_c)

Their partials per row (:func:`partials`) are linear in the parameter, so their effect on
the predicted value is ``partials · p``. ``consider``: Schmidt–Kalman (Schmidt 1966;
Bierman, *Factorization Methods*, §VIII): the parameters stay in P with their prior and
their cross-covariances but are never corrected, so the reported σ includes them.
"""

from __future__ import annotations

import numpy as np

NAMES = ("survey_e", "survey_n", "survey_u", "clock", "azimuth_bias", "elevation_bias",
         "troposphere_range", "troposphere_elevation", "clock_drift")
N_PARAM = len(NAMES)


def prior_sigmas(options, n_stations: int) -> np.ndarray:
    """(S, N_PARAM) a-priori 1σ, SI (0: not a state)."""
    tropo = options.troposphere_scale_sigma if options.troposphere == "model" else 0.0
    row = [options.station_survey_sigma_m] * 3 + [options.clock_offset_sigma_ms * 1e-3,
                                                  options.angle_bias_sigma_mrad * 1e-3,
                                                  options.angle_bias_sigma_mrad * 1e-3, tropo, tropo,
                                                  options.clock_drift_sigma_ms_h * 1e-3 / 3600.0]
    return np.tile(np.asarray(row, float), (n_stations, 1))


def uses(kind: str, index: int) -> bool:
    """Whether parameter ``index`` acts on rows of ``kind``."""
    name = NAMES[index]
    if name == "azimuth_bias":
        return kind == "azimuth"
    if name == "elevation_bias":
        return kind == "elevation"
    if name == "troposphere_range":
        return kind in ("range", "range_rate")
    if name == "troposphere_elevation":
        return kind == "elevation"
    return True


def partials(kinds, stations, H_ecef, v_ecef, a_ecef, geometry, tropo_range, tropo_elevation,
             dt_clock=None) -> np.ndarray:
    """(R, N_PARAM) ∂h/∂p of each row with respect to its own station's parameters.

    H_ecef (R, 6) = ∂h/∂[r_ecef, v_ecef]; v_ecef, a_ecef the Earth-relative velocity and
    acceleration (ECEF); tropo_range / tropo_elevation the closed form's partials in a relative
    refractivity scale (``troposphere.modifier``; 0 when not modelled); dt_clock (R,) t − t_c,
    the row's time since the clock epoch (None: 0)."""
    kinds = np.asarray(kinds, dtype=str)
    R = len(kinds)
    out = np.zeros((R, N_PARAM))
    C = geometry.C_enu_ecef[np.asarray(stations, int)]
    out[:, 0:3] = -np.einsum("ni,nji->nj", H_ecef[:, :3], C)     # d = r − r_s, r_s += Cᵀ·δ_enu
    h_dot = np.einsum("ni,ni->n", H_ecef[:, :3], v_ecef) + np.einsum("ni,ni->n", H_ecef[:, 3:], a_ecef)
    out[:, 3] = -h_dot
    out[:, 4] = kinds == "azimuth"
    out[:, 5] = kinds == "elevation"
    out[:, 6] = np.where((kinds == "range") | (kinds == "range_rate"), tropo_range, 0.0)
    out[:, 7] = np.where(kinds == "elevation", tropo_elevation, 0.0)
    if dt_clock is not None:
        out[:, 8] = -h_dot * dt_clock
    return out
