"""The estimator as a stage of a simulated run: what the filter is told, and its prior.

The filter is told the error magnitudes the scenario states (a consistent filter models
the errors the world has): every ``estimate.*`` sensor field the scenario leaves unset
(null, also in a resolved scenario text) is taken from the sensor sections — Table 1 terms as 1σ (a ``fixed`` value counts at its size),
accelerometer noise, the velocity count, the resolver quantization and noise, the largest
station range bias. Fields set in the scenario are used as they are (a mis-modelling
study sets them). The a-priori initial state is the truth at the first strapdown sample
plus a draw from the prior σ, from its own seed stream.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline

from estimator.filter import SENSOR_DEFAULTS, EstimatorOptions
from estimator.records import InitialState


def _size(settings, term: str) -> float:
    """A term's 1σ, or the size of its ``fixed`` value when that is larger (YAML units)."""
    sigma = settings.sigma(term)
    fixed = getattr(settings.fixed, term)
    if fixed is not None:
        sigma = max(sigma, float(np.max(np.abs(np.asarray(fixed, float)))))
    return sigma


def estimator_options(scenario) -> EstimatorOptions:
    """The scenario's ``estimate`` section with its unset (null) sensor fields derived from
    the scenario's sensors (a field set in the scenario is kept)."""
    imu = scenario.sensors.platform_imu
    resolver = math.hypot(imu.resolver_quantum_arcsec / math.sqrt(12.0), imu.resolver_noise_arcsec)
    biases = [abs(s.range_bias_m) for s in scenario.sensors.tracking.stations]
    return scenario.estimate.resolve(
        prior_attitude_arcsec=max(_size(imu, "misalignment_arcsec"), 1.0),
        prior_gyro_bias_deg_h=_size(imu, "gyro_bias_deg_h"),
        prior_accel_bias_ug=_size(imu, "accel_bias_ug"),
        prior_accel_scale_ppm=_size(imu, "accel_scale_factor_ppm"),
        prior_gyro_g_sensitive_deg_h_g=_size(imu, "gyro_g_sensitive_deg_h_g"),
        prior_gyro_g2_sensitive_deg_h_g2=_size(imu, "gyro_g2_sensitive_deg_h_g2"),
        prior_range_bias_m=max([SENSOR_DEFAULTS["prior_range_bias_m"], *biases]),
        accel_noise_ug=imu.accel_noise_ug,
        gyro_random_drift_deg_rt_h=imu.gyro_random_drift_deg_rt_h,
        velocity_quantum_mps=imu.velocity_quantum_cm_s * 1e-2,
        downlist_interval_s=1.0 / imu.downlist_rate_hz,
        attitude_noise_arcsec=(math.sqrt(2.0) * resolver, resolver, resolver))


def prior_seed(scenario_seed: int) -> np.random.SeedSequence:
    """The a-priori state's stream: child 3 of the scenario seed (the sensors use 0–2)."""
    return np.random.SeedSequence(scenario_seed, spawn_key=(3,))


def initial_state(truth, t0: float, options: EstimatorOptions, seed: int) -> InitialState:
    """Truth at ``t0`` plus N(0, σ²) per axis with the prior's position and velocity σ."""
    rng = np.random.default_rng(prior_seed(seed))
    r = CubicSpline(truth.t, truth.r_m50, axis=0)(t0)
    v = CubicSpline(truth.t, truth.v_m50, axis=0)(t0)
    dr = options.prior_position_m * rng.standard_normal(3)
    dv = options.prior_velocity_mps * rng.standard_normal(3)
    return InitialState(t=t0, r_m50=r + dr, v_m50=v + dv)
