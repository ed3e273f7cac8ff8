"""The world the estimator does not share (issue 17): refraction, light time and the station
errors against independent references — published closed forms, an ODE ray integration,
a light-time iteration written here, and the first-order closed form of each term."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from estimator import light_time as est_light_time
from estimator import troposphere
from estimator.frames import OMEGA_EARTH_RAD_S, EarthFrames
from estimator.measurements import StationGeometry, predict
from sim.sensors import light_time, refraction
from sim.sensors.tracking import EFFECTS_OFF, Station, TrackingSettings, simulate, truth_ecef
from test_tracking import pass_truth, path_ecef, velocity_ecef

C = 299_792_458.0
R_EARTH = 6371e3
N_S, H = 315.0, 7350.0
EPOCH = "1981-04-14T17:42:30"


# ------------------------------------------------------------------ refraction

@pytest.mark.parametrize("elev_deg, tol_delay, tol_bend", [(30, 0.008, 0.028), (45, 0.003, 0.021),
                                                           (60, 0.001, 0.019), (80, 1e-4, 0.018)])
def test_ray_trace_matches_the_high_elevation_closed_forms(elev_deg, tol_delay, tol_bend):
    """Above 30° the ray trace agrees with the textbook forms ΔR = 1e-6·N_s·H/sin E and
    ε = 1e-6·N_s·cot E (Bean & Dutton 1966, §3.6) for a target above the troposphere (1000 km)."""
    e = np.radians(elev_deg)
    alt = 1000e3
    rho = -R_EARTH * np.sin(e) + np.sqrt((R_EARTH * np.sin(e)) ** 2 + alt ** 2 + 2 * R_EARTH * alt)
    delay, bend = refraction.trace([R_EARTH], [N_S], [H], [rho], [e])
    rel_delay = delay[0] / (1e-6 * N_S * H / np.sin(e)) - 1
    rel_bend = bend[0] / (1e-6 * N_S / np.tan(e)) - 1
    print(f"\n{elev_deg}°: delay {delay[0]:.3f} m ({rel_delay:+.2e}), bending {bend[0] * 1e3:.4f} mrad ({rel_bend:+.2e})")
    assert abs(rel_delay) < tol_delay and abs(rel_bend) < tol_bend


def _ray_ode(E_apparent, r_target):
    """The ray from the station at apparent elevation E, integrated as an ODE in the plane
    (dx/ds = u, du/ds = (∇n − (u·∇n)·u)/n, dL/ds = n) until it reaches radius r_target:
    returns (central angle, optical path)."""
    def n_and_grad(x):
        r = np.hypot(*x)
        N = 1e-6 * N_S * np.exp(-(r - R_EARTH) / H)
        return 1.0 + N, -N / H * x / r

    def rhs(s, y):
        x, u = y[:2], y[2:4]
        n, g = n_and_grad(x)
        return [*u, *((g - np.dot(u, g) * u) / n), n]

    hit = lambda s, y: np.hypot(y[0], y[1]) - r_target   # noqa: E731
    hit.terminal = True
    y0 = [0.0, R_EARTH, np.cos(E_apparent), np.sin(E_apparent), 0.0]
    sol = solve_ivp(rhs, (0.0, 5e6), y0, events=hit, rtol=1e-12, atol=1e-9, method="DOP853")
    x, y, L = sol.y_events[0][0][0], sol.y_events[0][0][1], sol.y_events[0][0][4]
    return np.arctan2(x, y), L


@pytest.mark.parametrize("elev_deg, rho_km", [(2.0, 300.0), (5.0, 600.0), (20.0, 100.0)])
def test_ray_trace_against_an_ode_integration_of_the_ray(elev_deg, rho_km):
    """The traced apparent elevation, shot as an ODE ray (scipy.integrate), reaches the target
    (miss < 5 mm) and its optical path is the straight range plus the traced delay (< 1 mm)."""
    e, rho = np.radians(elev_deg), rho_km * 1e3
    delay, bend = refraction.trace([R_EARTH], [N_S], [H], [rho], [e])
    r_t = np.sqrt(R_EARTH ** 2 + rho ** 2 + 2 * R_EARTH * rho * np.sin(e))
    phi_t = np.arctan2(rho * np.cos(e), R_EARTH + rho * np.sin(e))
    phi, L = _ray_ode(e + bend[0], r_t)
    miss = abs(phi - phi_t) * r_t
    print(f"\n{elev_deg}° {rho_km} km: delay {delay[0]:.4f} m (ODE {L - rho:.4f}), bending "
          f"{bend[0] * 1e3:.4f} mrad, miss {miss * 1e3:.3f} mm")
    assert miss < 5e-3
    assert abs((L - rho) - delay[0]) < 1e-3


def test_estimator_closed_form_against_the_ray_trace():
    """The estimator's closed form (same profile) leaves ≤ 0.1 % of the bending and ≤ 0.3 %
    (≤ 13 cm) of the delay over the tracked geometry (2–40°, 50–700 km) — measured 0.05 %,
    0.15 %, 6 cm; the straight ray alone, without the curvature term, leaves 2.1 % (0.92 m:
    the term is what the bound tests). At 2°, 600 km the CRPL scale height (6.9 km for
    N_s = 315) instead of the profile's 7.35 km moves the bending 3 %."""
    E = np.radians(np.repeat([2.0, 3.0, 5.0, 10.0, 20.0, 40.0], 4))
    rho = np.tile([50e3, 150e3, 400e3, 700e3], 6)
    d_w, b_w = refraction.trace(np.full(24, R_EARTH), np.full(24, N_S), np.full(24, H), rho, E)
    d_c, b_c = troposphere.correction(N_S, R_EARTH, rho, E, H)
    rel_d, rel_b = np.abs(d_c / d_w - 1), np.abs(b_c / b_w - 1)
    print(f"\nworst relative delay {rel_d.max():.2e} ({np.abs(d_c - d_w).max():.3f} m), bending {rel_b.max():.2e}")
    assert rel_d.max() < 0.003 and np.abs(d_c - d_w).max() < 0.13 and rel_b.max() < 1e-3
    _, b_crpl = troposphere.correction(N_S, R_EARTH, 600e3, np.radians(2.0))
    assert 0.02 < b_crpl / refraction.trace([R_EARTH], [N_S], [H], [600e3], [np.radians(2.0)])[1][0] - 1 < 0.06
    assert abs(troposphere.crpl_scale_height_m(315.0) - 6916.0) < 5.0      # Bean & Thayer's relation


def test_refraction_scale_partial_against_the_ray_trace():
    """The range partial of a relative refractivity error (the station's refraction-scale
    state) is delay − curvature term (the curvature is second order in N): against the ray
    trace's central difference in N_s (±2 %) over 2–40°, 50–700 km it is within 0.30 %
    (13 cm) — the delay itself as the partial was 1.5 % (0.65 m) off."""
    E = np.radians(np.repeat([2.0, 3.0, 5.0, 10.0, 20.0, 40.0], 4))
    rho = np.tile([50e3, 150e3, 400e3, 700e3], 6)
    trace = [refraction.trace(np.full(24, R_EARTH), np.full(24, N_S * f), np.full(24, H), rho, E)[0]
             for f in (1.02, 0.98)]
    reference = (trace[0] - trace[1]) / 0.04
    delay, curvature, _ = troposphere._correction_terms(np.full(24, N_S), np.full(24, R_EARTH), rho, E,
                                                        np.full(24, H))
    rel = np.abs((delay - curvature) / reference - 1)
    print(f"\nworst relative scale partial {rel.max():.2e}")
    assert rel.max() < 0.006


# ------------------------------------------------------------------ light time

@pytest.fixture(scope="module")
def frames():
    return EarthFrames(EPOCH)


STATION = Station(name="VAFB", latitude_deg=34.74, longitude_deg=-120.57, altitude_m=100.0)


def test_light_time_against_an_independent_iteration(frames):
    """Round-trip range, range rate and angles at reception: the world's solution and the
    estimator's closed form against root finding (brentq) on the analytic path, here."""
    geo = StationGeometry.from_stations(TrackingSettings(stations=[STATION]).stations_record())
    r_s = geo.r_ecef[0]
    r_m50 = lambda t: frames.ecef_to_m50(np.atleast_1d(t), path_ecef(np.atleast_1d(t)))  # noqa: E731
    t_R = np.array([500.0, 650.0, 800.0])

    def reference(tr):
        """Down-leg τ_d and up-leg τ_u as roots (brentq, in τ: a root in t ~ 1e3 s keeps
        only 1e-13 s), the range as the legs' mean length."""
        R_R = frames.C_m50_ecef(tr).apply(r_s)
        td = brentq(lambda x: x - np.linalg.norm(r_m50(tr - x)[0] - R_R) / C, 0.0, 0.01, xtol=1e-18)
        rb = r_m50(tr - td)[0]
        R_T = lambda x: frames.C_m50_ecef(tr - td - x).apply(r_s)   # noqa: E731
        tu = brentq(lambda x: x - np.linalg.norm(rb - R_T(x)) / C, 0.0, 0.01, xtol=1e-18)
        return 0.5 * (np.linalg.norm(rb - R_R) + np.linalg.norm(rb - R_T(tu))), frames.C_m50_ecef(tr).inv().apply(rb)

    ref = [reference(x) for x in t_R]
    rng_ref = np.array([x[0] for x in ref])
    rate_ref = np.array([(reference(x + 0.01)[0] - reference(x - 0.01)[0]) / 0.02 for x in t_R])
    stations = np.zeros(3, int)
    el_ref = predict(np.full(3, "elevation"), stations, np.array([x[1] for x in ref]), np.zeros((3, 3)), geo)

    rho, rate, r_app = light_time.observe(r_m50, frames, t_R, np.tile(r_s, (3, 1)), with_rate=True)
    el = predict(np.full(3, "elevation"), stations, r_app, np.zeros((3, 3)), geo)
    print(f"\nworld − reference: range {np.abs(rho - rng_ref).max():.1e} m, rate {np.abs(rate - rate_ref).max():.1e} m/s")
    assert np.max(np.abs(rho - rng_ref)) < 1e-6 and np.max(np.abs(rate - rate_ref)) < 1e-4
    assert np.max(np.abs(el - el_ref)) < 1e-10

    # the estimator's model from the state at t_R (r, v, a by central differences)
    h = 1e-2
    r, v = frames.ecef_to_m50(t_R, path_ecef(t_R), velocity_ecef(t_R))
    a = (r_m50(t_R + h) - 2 * r + r_m50(t_R - h)) / h ** 2
    kinds = np.array(["range", "range_rate", "elevation"])
    out = est_light_time.predict(kinds, stations, t_R, r, v, a, geo, frames)
    geometric = predict(kinds, stations, *truth_ecef_path(t_R), geo)
    print(f"\nlight time: range {rng_ref - geometric[0]} m (ref − geometric); estimator − ref "
          f"{out[0] - rng_ref[0]:.2e} m, {out[1] - rate_ref[1]:.2e} m/s, {out[2] - el_ref[2]:.2e} rad")
    assert abs(out[0] - rng_ref[0]) < 1e-3 and abs(out[1] - rate_ref[1]) < 2e-4 and abs(out[2] - el_ref[2]) < 1e-9


def truth_ecef_path(t):
    return path_ecef(t), velocity_ecef(t)


# ------------------------------------------------------------------ each error term alone

@pytest.fixture(scope="module")
def truth(frames):
    return pass_truth(frames, 20.0)


def world(**effect):
    quiet = dict(range_sigma_m=0.0, angle_sigma_mrad=0.0, range_rate_sigma_m_s=0.0, range_bias_sigma_m=0.0)
    return TrackingSettings(stations=[STATION, Station(name="EAFB", latitude_deg=34.96, longitude_deg=-117.91,
                                                       altitude_m=700.0)],
                            kinds=["range", "azimuth", "elevation", "range_rate"], start_s=450.0,
                            **{**quiet, **EFFECTS_OFF, **effect})


def errors_alone(truth, frames, **effect):
    tr, err = simulate(world(**effect), truth, frames, np.random.SeedSequence(4))
    return tr, {k: v[0] for k, v in err.items()}


def geometry_at_tags(tr, truth, frames):
    r, v = truth_ecef(truth, frames, tr.t)
    geo = StationGeometry.from_stations(tr.stations)
    _, H = predict(tr.kind, tr.station, r, v, geo, jacobian=True)
    return r, v, geo, H


def test_each_term_alone_against_its_closed_form(truth, frames):
    """Light time: Δρ = −ρ̇·ρ/c, Δel = −∂el/∂r·(v + ω×r)·ρ/c; survey: −∂h/∂r·δ; clock:
    −ḣ·δt; angle biases: the draw — each switched on alone (first order: the bounds sit
    within 2× of the second-order remainders measured)."""
    base, _ = errors_alone(truth, frames)
    r, v, geo, Hj = geometry_at_tags(base, truth, frames)
    rho = predict(np.full(len(base.t), "range"), base.station, r, v, geo)
    rate = predict(np.full(len(base.t), "range_rate"), base.station, r, v, geo)
    is_r, is_el = base.kind == "range", base.kind == "elevation"

    lt, _ = errors_alone(truth, frames, light_time=True)
    d = lt.value - base.value
    assert np.max(np.abs(d[is_r] - (-rate * rho / C)[is_r])) < 2e-3, np.max(np.abs(d[is_r] + (rate * rho / C)[is_r]))
    v_in = v + np.cross([0.0, 0.0, OMEGA_EARTH_RAD_S], r)            # inertial velocity in ECEF axes
    d_el = -np.einsum("ni,ni->n", Hj[:, :3], v_in) * rho / C
    assert np.max(np.abs(d[is_el] - d_el[is_el])) < 2e-8
    assert np.abs(d[is_r]).max() > 1.0                                   # it is metres

    sv, e_sv = errors_alone(truth, frames, station_survey_sigma_m=3.0)
    delta = np.einsum("sji,sj->si", geo.C_enu_ecef, e_sv["survey_enu_m"])[base.station]
    expect = -np.einsum("ni,ni->n", Hj[:, :3], delta)
    assert np.max(np.abs((sv.value - base.value) - expect)[is_r]) < 2e-3       # |δ|²/2ρ: 1.1 mm
    assert np.max(np.abs((sv.value - base.value) - expect)[is_el]) < 1e-7       # (δ/ρ)²: 4.5e-8 rad

    ck, e_ck = errors_alone(truth, frames, clock_offset_sigma_ms=1.0)
    same = base.t < base.t.max()                 # a row whose true time leaves the truth span is not taken
    assert np.array_equal(ck.t[ck.t < base.t.max()], base.t[same])
    h_dot = np.einsum("ni,ni->n", Hj[:, :3], v)
    expect = -h_dot * e_ck["clock_offset_s"][base.station]
    diff = (ck.value[ck.t < base.t.max()] - base.value[same]) - expect[same]
    assert np.max(np.abs(diff[is_r[same]])) < 1e-3
    assert np.abs(e_ck["clock_offset_s"]).max() > 1e-5

    ab, e_ab = errors_alone(truth, frames, angle_bias_sigma_mrad=0.05)
    assert np.allclose((ab.value - base.value)[is_el], e_ab["angle_bias_rad"][base.station, 1][is_el], atol=1e-15)
    assert np.all((ab.value - base.value)[is_r] == 0.0)

    tp, e_tp = errors_alone(truth, frames, troposphere=True)
    assert np.array_equal((tp.value - base.value)[is_r], e_tp["troposphere_range_m"][is_r])
    assert 1.0 < np.median((tp.value - base.value)[is_r]) < 100.0


def test_terms_draw_from_their_own_streams(truth, frames):
    """Adding a term never changes another's draw, nor the noise."""
    a, ea = errors_alone(truth, frames, station_survey_sigma_m=2.0, range_sigma_m=5.0)
    b, eb = errors_alone(truth, frames, station_survey_sigma_m=2.0, range_sigma_m=5.0,
                         angle_bias_sigma_mrad=0.02, troposphere=True, light_time=True)
    assert np.array_equal(ea["survey_enu_m"], eb["survey_enu_m"]) and np.array_equal(ea["noise"], eb["noise"])
    assert np.array_equal(ea["surface_refractivity_n"], eb["surface_refractivity_n"])
    # a clock offset moves the visible rows (the noise is drawn per row); the other draws stay
    c, ec = errors_alone(truth, frames, station_survey_sigma_m=2.0, range_sigma_m=5.0, clock_offset_sigma_ms=0.1,
                         angle_bias_sigma_mrad=0.02)
    assert np.array_equal(ec["survey_enu_m"], ea["survey_enu_m"]) and np.array_equal(ec["angle_bias_rad"], eb["angle_bias_rad"])


def test_estimator_station_partials_reproduce_the_world(truth, frames):
    """The filter's station-parameter partials (estimator.station_parameters) times the drawn
    survey, clock and angle-bias errors reproduce what the world did with them."""
    from estimator import station_parameters as stpar

    effect = dict(station_survey_sigma_m=3.0, clock_offset_sigma_ms=0.5, angle_bias_sigma_mrad=0.05)
    base, _ = errors_alone(truth, frames)
    on, err = errors_alone(truth, frames, **effect)
    keep = base.t < base.t.max()
    assert np.array_equal(on.t[on.t < base.t.max()], base.t[keep])
    r, v, geo, Hj = geometry_at_tags(base, truth, frames)
    h = 1e-3
    a = (truth_ecef(truth, frames, base.t + h)[1] - truth_ecef(truth, frames, base.t - h)[1]) / (2 * h)
    D = stpar.partials(base.kind, base.station, Hj, v, a, geo, np.zeros(len(base.t)), np.zeros(len(base.t)))
    p = np.zeros((2, stpar.N_PARAM))
    p[:, 0:3] = err["survey_enu_m"]
    p[:, 3] = err["clock_offset_s"]
    p[:, 4:6] = err["angle_bias_rad"]
    predicted = np.einsum("np,np->n", D, p[base.station])[keep]
    actual = on.value[on.t < base.t.max()] - base.value[keep]
    for kind, tol in (("range", 2e-3), ("elevation", 1e-7), ("azimuth", 1e-7), ("range_rate", 6e-5)):
        rows = base.kind[keep] == kind
        worst = np.abs(actual[rows] - predicted[rows]).max()
        print(f"\n{kind}: world effect rms {np.sqrt(np.mean(actual[rows] ** 2)):.3e}, partials miss {worst:.1e}")
        assert worst < tol, (kind, worst)


def test_clock_drift_alone_against_its_partial(truth, frames):
    """A station clock drifting by ḋ (the world reads t − ḋ·(t − start_s)) against the
    estimator's clock-drift partial −ḣ·(t − t_c) (estimator.station_parameters) times the draw."""
    from estimator import station_parameters as stpar

    base, _ = errors_alone(truth, frames)
    on, err = errors_alone(truth, frames, clock_drift_sigma_ms_h=20.0)
    keep = base.t < base.t.max()
    assert np.array_equal(on.t[on.t < base.t.max()], base.t[keep])
    r, v, geo, Hj = geometry_at_tags(base, truth, frames)
    h = 1e-3
    a = (truth_ecef(truth, frames, base.t + h)[1] - truth_ecef(truth, frames, base.t - h)[1]) / (2 * h)
    zero = np.zeros(len(base.t))
    D = stpar.partials(base.kind, base.station, Hj, v, a, geo, zero, zero, base.t - 450.0)   # t_c = start_s
    k = stpar.NAMES.index("clock_drift")
    predicted = (D[:, k] * err["clock_drift"][base.station])[keep]
    actual = on.value[on.t < base.t.max()] - base.value[keep]
    assert np.abs(err["clock_drift"]).max() * 3600e3 > 5.0                # ms/h: the effect is there
    # bounds 2x the second-order remainders measured (1.6e-4 m, 7.1e-9 / 3.4e-8 rad, 1.6e-5 m/s)
    for kind, tol in (("range", 4e-4), ("elevation", 1.5e-8), ("azimuth", 7e-8), ("range_rate", 3.5e-5)):
        rows = base.kind[keep] == kind
        worst = np.abs(actual[rows] - predicted[rows]).max()
        print(f"\nclock drift, {kind}: world effect max {np.abs(actual[rows]).max():.3e}, partial misses {worst:.1e}")
        assert np.abs(actual[rows]).max() > 10 * worst
        assert worst < tol, (kind, worst)


# ------------------------------------------------------------------ the estimator in that world

def test_bet_in_the_world_with_every_effect(sts1_truth, tmp_path):
    """sts1_nominal as it is (every tracking and platform effect on, modelled or estimated):
    the BET stays inside its formal σ (seed 1 measured 3.58 m tracked, 4.23 cm/s, 81.7 m
    whole with issue 17's platform effects; 2.75 m, 52.3 m before them; 1.52 m with every
    tracking effect off), and the station and platform terms it solved sit within 3.5σ of
    the draws."""
    from sim.runner import run

    scenario, truth = sts1_truth
    r = run(scenario, tmp_path / "world.h5", truth=truth)
    b = r.summary["bet"]
    print(f"\nBET tracked {b['tracked_pos_rms_m']:.2f} m (σ {b['tracked_sigma_pos_rms_m']:.2f}), "
          f"{b['tracked_vel_rms_mps'] * 100:.2f} cm/s, {b['tracked_att_rms_deg'] * 3600:.1f}″; whole "
          f"{b['pos_rms_m']:.1f} m; within 3σ tracked {b['within_3sigma_fraction_tracked']:.4f}")
    assert r.estimate.converged and np.all(r.estimate.residuals.accepted)
    assert b["within_3sigma_fraction_tracked"] >= 0.99 and b["within_3sigma_fraction"] >= 0.99
    assert b["tracked_pos_rms_m"] <= 5.5 and b["tracked_vel_rms_mps"] <= 0.05 and b["pos_rms_m"] <= 105.0
    assert 0.5 <= b["tracked_pos_rms_m"] / b["tracked_sigma_pos_rms_m"] <= 1.6
    # the station parameters the filter solved, against the draws (z-scores)
    from estimator.station_parameters import NAMES
    drawn = r.sensors.errors["tracking"]
    true = np.zeros_like(r.estimate.station_parameters)
    true[:, 0:3] = drawn["survey_enu_m"][0]
    true[:, 3] = drawn["clock_offset_s"][0]
    true[:, 4:6] = drawn["angle_bias_rad"][0]
    sig = r.estimate.station_parameters_sigma
    z = (r.estimate.station_parameters[:, :6] - true[:, :6]) / sig[:, :6]
    print("station parameter z:", dict(zip(NAMES[:6], np.round(z, 2).T.tolist())))
    assert np.all(sig[:, :6] > 0) and np.max(np.abs(z)) < 3.5
    # the platform's non-orthogonality, scale-factor asymmetry and Gauss–Markov drift at t0
    terms = r.summary["terms"]
    z = [v for name in ("accel_nonorthogonality", "accel_scale_asymmetry", "gyro_markov_drift")
         for v in terms[name]["z"]]
    print("platform term z:", np.round(z, 2).tolist())
    assert len(z) == 12 and np.max(np.abs(z)) < 3.5
