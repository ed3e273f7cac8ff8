"""The estimator's output record: the best estimated trajectory (BET) and its filter.

An :class:`Estimate` holds, on the filter epochs, the smoothed (BET) and the forward
filtered trajectory — M50 position, inertial velocity, body attitude — each with its
9×9 error covariance (δr, δv, δθ; δθ in M50 axes, C_true = exp([δθ×])·C_estimate),
the estimated sensor error terms and station range biases with their σ, every tracking
residual and the iteration history. HDF5 layout: group ``/estimate/<formulation>``
(README.md, "HDF5 layout").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import h5py
import numpy as np

from estimator.h5store import QUATERNION_ORDER, read_array, read_group, write_array

TERM_UNITS = {"gyro_bias": "rad/s", "accel_bias": "m/s^2", "accel_scale": "1",
              "gyro_g_sensitive": "(rad/s)/(m/s^2)", "gyro_g2_sensitive": "(rad/s)/(m/s^2)^2",
              "misalignment": "rad", "accel_nonorthogonality": "rad", "accel_scale_asymmetry": "1",
              "gyro_markov_drift": "rad/s",
              **{f"acip_{t}{c}": u for t, u in (("rate_bias", "rad/s"), ("rate_scale_factor", "1"),
                                                 ("rate_misalignment", "rad"), ("accel_bias", "m/s^2"),
                                                 ("accel_scale_factor", "1"), ("accel_misalignment", "rad"))
                 for c in ("", "_calibration")}}
"""The error terms an estimate may carry (platform axes), with their SI units."""


@dataclass
class StateHistory:
    """Trajectory on the epochs: r, v (E, 3) M50; q (E, 4) C_M50_body scalar-first;
    P (E, 9, 9) covariance of [δr, δv, δθ] (m, m/s, rad; δθ in M50 axes)."""

    r_m50: np.ndarray
    v_m50: np.ndarray
    q_m50_body: np.ndarray
    P: np.ndarray

    @staticmethod
    def navigation_block(P: np.ndarray, full_index: np.ndarray) -> np.ndarray:
        """(E, 9, 9) the [δr, δv, δθ] block of per-epoch covariances ``P`` (E, n, n) on a
        filter's active states, ``full_index`` each active state's place in its full layout
        (the navigation states first, 0–8; inactive ones zero)."""
        nav = np.flatnonzero(full_index < 9)
        out = np.zeros((len(P), 9, 9))
        out[:, full_index[nav][:, None], full_index[nav][None, :]] = P[:, nav[:, None], nav[None, :]]
        return out

    def sigma(self, group: str) -> np.ndarray:
        """Per-axis 1σ (E, 3) of ``"pos"``, ``"vel"`` or ``"att"``."""
        k = {"pos": 0, "vel": 3, "att": 6}[group]
        return np.sqrt(np.einsum("eii->ei", self.P[:, k:k + 3, k:k + 3]))

    def to_h5(self, g: h5py.Group) -> None:
        write_array(g, "r_m50", self.r_m50, "m", frame="M50")
        write_array(g, "v_m50", self.v_m50, "m/s", frame="M50 inertial")
        write_array(g, "q_m50_body", self.q_m50_body, "1", order=QUATERNION_ORDER,
                    description="C_M50_body")
        write_array(g, "P", self.P, "SI (m, m/s, rad)",
                    description="covariance of [dr, dv, dtheta], M50 axes; C_true = exp([dtheta x]) C_est")
        for name, units in (("pos", "m"), ("vel", "m/s"), ("att", "rad")):
            write_array(g, f"sigma_{name}", self.sigma(name), units, frame="M50 axes",
                        description="1-sigma per axis, sqrt(diag P)")

    @classmethod
    def from_h5(cls, g: h5py.Group) -> "StateHistory":
        return cls(r_m50=read_array(g, "r_m50", (3,)), v_m50=read_array(g, "v_m50", (3,)),
                   q_m50_body=read_array(g, "q_m50_body", (4,)), P=read_array(g, "P", (9, 9)))


@dataclass
class Residuals:
    """One row per tracking measurement offered to the filter (final iteration).

    innovation: z − h(prediction) before the update, the prior of the forward filter;
    sigma: the measurement σ used; nis: innovation² / (H P Hᵀ + σ²); postfit: z − h(BET);
    accepted: used in the update; reason: why not ('' when accepted).
    """

    t: np.ndarray
    station: np.ndarray
    kind: np.ndarray
    value: np.ndarray
    sigma: np.ndarray
    innovation: np.ndarray
    nis: np.ndarray
    postfit: np.ndarray
    accepted: np.ndarray
    reason: np.ndarray

    def to_h5(self, g: h5py.Group) -> None:
        write_array(g, "t", self.t, "s")
        write_array(g, "station", self.station.astype(np.int32), "1",
                    description="index into /tracking/stations")
        write_array(g, "kind", np.asarray(self.kind, dtype=str), "1")
        for name in ("value", "sigma", "innovation", "postfit"):
            write_array(g, name, getattr(self, name), "SI per kind (m, rad, m/s)")
        write_array(g, "nis", self.nis, "1", description="normalized innovation squared")
        write_array(g, "accepted", self.accepted.astype(bool), "1")
        write_array(g, "reason", np.asarray(self.reason, dtype=str), "1")

    @classmethod
    def from_h5(cls, g: h5py.Group) -> "Residuals":
        return cls(t=read_array(g, "t"), station=read_array(g, "station", dtype=int),
                   kind=read_array(g, "kind", dtype=str), value=read_array(g, "value"),
                   sigma=read_array(g, "sigma"), innovation=read_array(g, "innovation"),
                   nis=read_array(g, "nis"), postfit=read_array(g, "postfit"),
                   accepted=read_array(g, "accepted", dtype=bool),
                   reason=read_array(g, "reason", dtype=str))

    def accepted_span(self) -> tuple[float, float] | None:
        """First and last accepted measurement time (the tracked arc), or None."""
        if not np.any(self.accepted):
            return None
        return float(self.t[self.accepted].min()), float(self.t[self.accepted].max())


@dataclass
class Estimate:
    """The estimator's result (see the module docstring)."""

    formulation: str
    t: np.ndarray
    smoothed: StateHistory
    filtered: StateHistory
    terms: dict[str, tuple[np.ndarray, np.ndarray]]
    """name → (value, σ), each (3,), SI, platform axes (see :data:`TERM_UNITS`)."""
    range_bias_m: np.ndarray
    range_bias_sigma_m: np.ndarray
    """Per station (S,); σ = 0 where the bias is not estimated."""
    residuals: Residuals
    iterations: int
    converged: bool
    terms_unit: int = 0
    """The IMU unit whose error terms ``terms`` are (the one that fed most samples)."""
    terms_by_unit: dict = field(default_factory=dict)
    """unit → terms like ``terms``, when several units fed the data (hybrid: a block each)."""
    history: list[dict] = field(default_factory=list)
    """Per iteration: ``iteration``, ``cost`` (MAP cost of that iteration's nominal),
    ``max_correction_sigma`` (largest smoothed initial-state/term correction in units of its
    σ), ``rows_in_cost``, and when a step was taken ``step`` (its length) and
    ``cost_after_step``."""
    options_json: str = "{}"
    station_parameters: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    """(S, N_PARAM) the station parameters of ``estimator.station_parameters.NAMES``, SI (0 where
    not a state)."""
    station_parameters_sigma: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    """(S, N_PARAM) their σ (the prior's for a considered one; 0 where not a state)."""

    def to_h5(self, parent: h5py.Group) -> h5py.Group:
        g = parent.require_group(f"estimate/{self.formulation}")
        g.attrs["formulation"] = self.formulation
        g.attrs["iterations"] = self.iterations
        g.attrs["converged"] = bool(self.converged)
        g.attrs["history_json"] = json.dumps(self.history)
        g.attrs["options_json"] = self.options_json
        write_array(g, "t", self.t, "s")
        self.smoothed.to_h5(g.require_group("smoothed"))
        self.filtered.to_h5(g.require_group("filtered"))
        tg = g.require_group("terms")
        for name, (value, sigma) in self.terms.items():
            axes = "ACIP sensor axes" if name.startswith("acip_") else "platform axes"
            write_array(tg, name, value, TERM_UNITS[name], frame=axes)
            write_array(tg, f"{name}_sigma", sigma, TERM_UNITS[name], frame=axes)
        tg.attrs["unit"] = self.terms_unit
        for unit, terms in self.terms_by_unit.items():
            ug = tg.require_group(f"imu/{unit}")
            for name, (value, sigma) in terms.items():
                write_array(ug, name, value, TERM_UNITS[name], frame="platform axes of this unit")
                write_array(ug, f"{name}_sigma", sigma, TERM_UNITS[name], frame="platform axes of this unit")
        write_array(tg, "range_bias", self.range_bias_m, "m", description="per station")
        write_array(tg, "range_bias_sigma", self.range_bias_sigma_m, "m",
                    description="per station; 0 where not estimated")
        if len(self.station_parameters):
            from estimator.station_parameters import NAMES
            for name, arr in (("station_parameters", self.station_parameters),
                              ("station_parameters_sigma", self.station_parameters_sigma)):
                write_array(tg, name, arr, "SI", description="per station: " + ", ".join(NAMES)
                            + " (m, m, m, s, rad, rad, 1, 1); 0 where not a state")
        self.residuals.to_h5(g.require_group("residuals"))
        return g

    @classmethod
    def from_h5(cls, parent: h5py.Group, formulation: str) -> "Estimate":
        g = read_group(parent, f"estimate/{formulation}")
        tg = read_group(g, "terms")
        terms = {name: (read_array(tg, name), read_array(tg, f"{name}_sigma"))
                 for name in TERM_UNITS if name in tg}
        by_unit = {}
        if "imu" in tg:
            for unit, ug in tg["imu"].items():
                by_unit[int(unit)] = {name: (read_array(ug, name), read_array(ug, f"{name}_sigma"))
                                      for name in TERM_UNITS if name in ug}
        return cls(formulation=formulation, t=read_array(g, "t"), terms_unit=int(tg.attrs.get("unit", 0)),
                   terms_by_unit=by_unit,
                   smoothed=StateHistory.from_h5(read_group(g, "smoothed")),
                   filtered=StateHistory.from_h5(read_group(g, "filtered")), terms=terms,
                   range_bias_m=read_array(tg, "range_bias"),
                   range_bias_sigma_m=read_array(tg, "range_bias_sigma"),
                   residuals=Residuals.from_h5(read_group(g, "residuals")),
                   iterations=int(g.attrs["iterations"]), converged=bool(g.attrs["converged"]),
                   history=json.loads(g.attrs.get("history_json", "[]")),
                   options_json=str(g.attrs.get("options_json", "{}")),
                   **({"station_parameters": read_array(tg, "station_parameters"),
                       "station_parameters_sigma": read_array(tg, "station_parameters_sigma")}
                      if "station_parameters" in tg else {}))

    def corrections(self):
        """The solved gyro bias, accelerometer bias and scale factor as the preprocessor's
        eq. 4–5 corrections (:class:`estimator.preprocess.Corrections`). The g- and
        g²-sensitive drift have no preprocessor counterpart and are left out."""
        from estimator.preprocess import Corrections
        zero = (np.zeros(3), np.zeros(3))
        return Corrections(platform_drift=self.terms.get("gyro_bias", zero)[0],
                           accel_bias=self.terms.get("accel_bias", zero)[0],
                           accel_scale=self.terms.get("accel_scale", zero)[0])

    @staticmethod
    def formulations_in(parent: h5py.Group) -> list[str]:
        return sorted(parent["estimate"].keys()) if "estimate" in parent else []
