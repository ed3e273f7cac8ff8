"""Study: formulations compared on paired Monte Carlo runs (issue 15, hybrid vs classical).

Reads ``bet montecarlo`` output files of one scenario and seed that differ only in
``estimate.formulation`` and the platforms' initial misalignment ε0
(``sensors.platform_imu.fixed.misalignment_arcsec``); run k has the same seed, so the same
sensors, radar noise and prior draws, in every file (paired; the script checks the seeds).
Prints, per arm (formulation, ε0):

- the BET's Monte Carlo rms error (3-axis, pooled over the runs' epochs) on the tracked
  arc (first to last accepted radar sample of each run) and the whole entry;
- per arc (tracked / untracked) and whole: σ-ratio p/v/a, NEES in band, mean NEES — the
  statistics ``bet montecarlo --json`` reports (``arcs``, ``sigma_ratio``,
  ``nees_in_band_fraction``), computed by the same :func:`sim.montecarlo.statistics` on the
  paired runs;
- the rms ε0 z-score (formulations that estimate ε0);

and, for every arm against the hybrid at the same ε0, the paired per-run differences
hybrid − other of each run's rms error (mean, sd, standard error, range), the ratio of the
Monte Carlo rms (other / hybrid), and the estimate-to-estimate difference of the BETs
(rms, max, max against the smaller formal σ)::

    python tests/benchmarks/study_paired_formulations.py MC1.h5 MC2.h5 [...]

Files still being written (``FILE.h5.runs/``) are read as far as they go; only runs present
in every file of an ε0 are used.
"""
import glob, json, os, sys

import h5py
import numpy as np
import yaml

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from sim.montecarlo import GROUPS, statistics
from sim.run_store import read_record

AS = 648000.0 / np.pi
SCALE = {"pos": (1.0, "m"), "vel": (100.0, "cm/s"), "att": (AS, "″")}
SUMMARY = {"pos": ("pos_rms_m", 1.0), "vel": ("vel_rms_mps", 100.0), "att": ("att_rms_arcsec", 1.0)}


def _eps0(identity: str) -> str:
    m = yaml.safe_load(identity)["sensors"]["platform_imu"].get("fixed", {}).get("misalignment_arcsec", [0, 0, 0])
    m = [float(x) for x in (m if isinstance(m, (list, tuple)) else [m] * 3)]
    return "0" if not any(m) else f"{m[0] / 3600:g}°" if len(set(m)) == 1 else str(m)


def load(path):
    """(formulation, ε0 label, {k: record}) of one finished or partial Monte Carlo file."""
    out = {}
    if os.path.exists(path):
        with h5py.File(path) as h:
            identity = str(h.attrs["identity_yaml"])
            for key, g in h["montecarlo/runs"].items():
                r = read_record(g, f"{path}:{key}")
                out[r["k"]] = r
    else:
        identity = open(f"{path}.runs/identity.yaml").read()
        for p in glob.glob(f"{path}.runs/run-*.h5"):
            with h5py.File(p) as h:
                r = read_record(h["/"], p)
                out[r["k"]] = r
    form = json.loads(next(iter(out.values()))["summary_json"])["formulation"]
    return form, _eps0(identity), out


def on_grid(records):
    """Each run's BET error, σ and tracked mask on the common 1 Hz grid (as statistics())."""
    t0 = max(r["t"][0] for r in records); t1 = min(r["t"][-1] for r in records)
    grid = np.arange(np.ceil(t0 - 1e-6), np.floor(t1 + 1e-6) + 1.0)
    idx = [np.searchsorted(r["t"], grid) for r in records]
    err = np.stack([np.asarray(r["bet_error"][i], float) for r, i in zip(records, idx)])
    sig = np.stack([np.asarray(r["bet_sigma"][i], float) for r, i in zip(records, idx)])
    trk = np.stack([(grid >= r["tracked_s"][0]) & (grid <= r["tracked_s"][1]) for r in records])
    return err, sig, trk


def arm_table(records):
    s = statistics(records)["json"]
    err, sig, trk = on_grid(records)
    row = {"N": len(records), "nonfinite_sigma_run_epochs": int((~np.isfinite(sig)).any(axis=2).sum())}
    for arc, m in (("tracked", trk), ("whole", np.ones_like(trk))):
        for g, sl in GROUPS.items():
            row[f"{arc}_{g}"] = float(np.sqrt(np.sum(err[..., sl] ** 2, axis=-1)[m].mean()))
    for arc in ("tracked", "untracked"):
        a = s["arcs"][arc]
        row[f"{arc}_ratio"] = [a["sigma_ratio"][g] for g in GROUPS]
        row[f"{arc}_nees_in_band"], row[f"{arc}_nees_mean"] = a["nees_in_band_fraction"], a["nees_mean"]
    row["whole_ratio"] = [s["sigma_ratio"][g] for g in GROUPS]
    row["whole_nees_in_band"] = s["nees_in_band_fraction"]
    row["filter_arcs"] = {arc: ([s["filter_arcs"][arc]["sigma_ratio"][g] for g in GROUPS],
                                s["filter_arcs"][arc]["nees_in_band_fraction"]) for arc in ("tracked", "untracked")}
    z = []
    for r in records:
        zz = json.loads(r["summary_json"]).get("terms", {}).get("misalignment", {}).get("z")
        if zz is not None:
            z.append(zz)
    row["eps_z_rms"] = float(np.sqrt(np.mean(np.square(z)))) if z else float("nan")
    return row


def fmt3(v):
    return "/".join("—" if x is None or not np.isfinite(x) else f"{x:.3f}" for x in v)


def main(paths):
    arms = {}
    for p in paths:
        form, eps, runs = load(p)
        arms[(eps, form)] = runs
    print("| ε0 per axis | formulation | N | tracked pos / vel / att | whole entry pos / vel / att "
          "| σ-ratio tracked p/v/a | σ-ratio untracked p/v/a | σ-ratio whole p/v/a "
          "| NEES in band tracked / untracked / whole | NEES mean tracked / untracked | ε0 z rms |")
    print("|" + "---|" * 11)
    notes, tables = [], {}
    for eps in sorted({e for e, _ in arms}, key=lambda e: (e != "0", e)):
        forms = sorted((f for e, f in arms if e == eps), key=lambda f: (f != "hybrid", f))
        common = sorted(set.intersection(*[set(arms[(eps, f)]) for f in forms]))
        for k in common:
            seeds = {arms[(eps, f)][k]["seed"] for f in forms}
            if len(seeds) != 1:
                sys.exit(f"run {k} at ε0 {eps}: seeds differ between formulations {seeds}: not paired")
        for f in forms:
            r = arm_table([arms[(eps, f)][k] for k in common])
            tables[(eps, f)] = r
            print(f"| {eps} | {f} | {r['N']} | {r['tracked_pos']:.3f} m / {100 * r['tracked_vel']:.3f} cm/s / "
                  f"{AS * r['tracked_att']:.2f}″ | {r['whole_pos']:.2f} m / {100 * r['whole_vel']:.2f} cm/s / "
                  f"{AS * r['whole_att']:.2f}″ | {fmt3(r['tracked_ratio'])} | {fmt3(r['untracked_ratio'])} | "
                  f"{fmt3(r['whole_ratio'])} | {r['tracked_nees_in_band']:.3f} / {r['untracked_nees_in_band']:.3f} / "
                  f"{r['whole_nees_in_band']:.3f} | {r['tracked_nees_mean']:.2f} / {r['untracked_nees_mean']:.2f} | "
                  f"{r['eps_z_rms']:.2f} |")
            if r["nonfinite_sigma_run_epochs"]:
                notes.append(f"{f} at ε0 {eps}: {r['nonfinite_sigma_run_epochs']} run-epochs with a non-finite σ")
            fa = r["filter_arcs"]
            notes.append(f"{f} at ε0 {eps}: forward filter σ-ratio tracked {fmt3(fa['tracked'][0])} "
                         f"(NEES in band {fa['tracked'][1]:.3f}), untracked {fmt3(fa['untracked'][0])} "
                         f"(NEES in band {fa['untracked'][1]:.3f})")
        if "hybrid" not in forms:
            continue
        hy = arms[(eps, "hybrid")]
        for f in forms:
            if f == "hybrid":
                continue
            ot = arms[(eps, f)]
            print(f"\nε0 {eps}: paired hybrid − {f}, N = {len(common)} (per-run rms error; mean ± sd, s.e., range;"
                  f" MC rms ratio {f} / hybrid)")
            for arc, prefix in (("tracked", "tracked_"), ("whole", "")):
                for g, (key, sc) in SUMMARY.items():
                    d = np.array([sc * (json.loads(hy[k]["summary_json"])["bet"][prefix + key]
                                        - json.loads(ot[k]["summary_json"])["bet"][prefix + key]) for k in common])
                    ratio = tables[(eps, f)][f"{arc}_{g}"] / tables[(eps, "hybrid")][f"{arc}_{g}"]
                    sd = d.std(ddof=1) if len(d) > 1 else float("nan")
                    print(f"  {arc:8s} {g}: {d.mean():+.4g} ± {sd:.4g} {SCALE[g][1]} (s.e. {sd / np.sqrt(len(d)):.2g}; "
                          f"{d.min():+.4g} … {d.max():+.4g}); MC rms ratio {ratio:.3f}")
            # estimate-to-estimate: err_hybrid − err_other = BET_hybrid − BET_other (same truth)
            eh, sh, th = on_grid([hy[k] for k in common])
            eo, so, _ = on_grid([ot[k] for k in common])
            for arc, m in (("tracked", th), ("whole", np.ones_like(th))):
                for g, sl in GROUPS.items():
                    mag = np.linalg.norm((eh - eo)[..., sl], axis=-1)[m]
                    sg = np.linalg.norm(np.minimum(sh, so)[..., sl], axis=-1)[m]
                    sg = np.where(np.isfinite(sg) & (sg > 0), sg, np.inf)
                    sc, u = SCALE[g]
                    print(f"  BET_hybrid − BET_{f}, {arc:8s} {g}: rms {sc * np.sqrt(np.mean(mag ** 2)):.4g} {u}, "
                          f"max {sc * mag.max():.4g} {u}, max |Δ|/σ {np.max(mag / sg):.4f}")
    for n in notes:
        print("note:", n)


if __name__ == "__main__":
    main(sys.argv[1:])
