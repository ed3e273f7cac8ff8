"""Study: formulations compared on paired Monte Carlo runs (issue 15, hybrid vs classical).

Reads ``bet montecarlo`` output files of one scenario and seed that differ only in
``estimate.formulation`` (run k has the same sensors and truth in each: paired) and prints,
per formulation, the BET's Monte Carlo rms error (3-axis) on the tracked arc and the whole
entry, the σ-ratio and the NEES-in-band fraction per arc, the rms ε0 z-score, and the
paired BET difference (the second file minus the first) against the smaller formal σ::

    python tests/benchmarks/study_paired_formulations.py HYBRID_MC.h5 CLASSICAL_MC.h5 [...]

Files still being written (``FILE.h5.runs/``) are read as far as they go.
"""
import glob, json, os, sys
import h5py, numpy as np
from scipy.stats import chi2

AS = 648000.0 / np.pi
paths = sys.argv[1:]


def _rec(h):
    return {"t": h["t"][()], "err": h["bet_error"][()], "sig": h["bet_sigma"][()],
            "nees": h["bet_nees"][()], "tracked": tuple(h.attrs["tracked_s"]),
            "summary": json.loads(h.attrs["summary_json"])}


def load(path):
    out = {}
    if os.path.exists(path):
        with h5py.File(path) as h:
            for k, g in h["montecarlo/runs"].items():
                out[int(g.attrs["k"])] = _rec(g)
            form = json.loads(h["montecarlo/runs"][next(iter(h["montecarlo/runs"]))].attrs["summary_json"])["formulation"]
        return form, out
    for p in glob.glob(f"{path}.runs/run-*.h5"):
        with h5py.File(p) as h:
            out[int(h.attrs["k"])] = _rec(h)
    form = next(iter(out.values()))["summary"]["formulation"]
    return form, out


loaded = [load(p) for p in paths]
forms = [f for f, _ in loaded]
data = {f: d for f, d in loaded}
common = sorted(set.intersection(*[set(d) for d in data.values()]))
print(f"{len(common)} paired runs")
rows = []
for f in forms:
    err = np.stack([data[f][k]["err"] for k in common])
    sig = np.stack([data[f][k]["sig"] for k in common])
    nees = np.stack([data[f][k]["nees"] for k in common])
    trk = np.stack([(data[f][k]["t"] >= data[f][k]["tracked"][0]) & (data[f][k]["t"] <= data[f][k]["tracked"][1]) for k in common])
    res = {}
    for arc, m in (("tracked", trk), ("whole", np.ones_like(trk))):
        for g, sl, scale in (("pos", slice(0, 3), 1.0), ("vel", slice(3, 6), 1.0), ("att", slice(6, 9), AS)):
            ok = m & np.all(np.isfinite(sig[:, :, sl]), axis=2)
            res["nonfinite_sigma_epochs"] = res.get("nonfinite_sigma_epochs", 0) + int((m & ~ok).sum())
            e2 = np.sum(err[:, :, sl] ** 2, axis=2)[m]
            s2 = np.sum(sig[:, :, sl] ** 2, axis=2)[ok]
            res[f"{arc}_{g}"] = np.sqrt(e2.mean()) * scale
            res[f"{arc}_{g}_ratio"] = np.sqrt(e2.mean() / s2.mean())
        # NEES in band on this arc: epochs where ≥ 1 run is in the arc, mean over those runs
        n_in = m.sum(axis=0)
        use = n_in > 0
        mean = np.where(use, np.nansum(np.where(m, nees, 0), axis=0) / np.maximum(n_in, 1), np.nan)
        lo = chi2.ppf(0.025, 9 * n_in[use]) / n_in[use]; hi = chi2.ppf(0.975, 9 * n_in[use]) / n_in[use]
        res[f"{arc}_nees_in_band"] = float(np.mean((mean[use] >= lo) & (mean[use] <= hi)))
        res[f"{arc}_nees_mean"] = float(np.nanmean(nees[m]))
    z = np.array([data[f][k]["summary"].get("terms", {}).get("misalignment", {}).get("z") or [np.nan] * 3 for k in common], float)
    res["eps_z_rms"] = float(np.sqrt(np.nanmean(z ** 2))) if np.isfinite(z).any() else float("nan")
    rows.append((f, res))
hdr = "| formulation | N | tracked pos m | vel cm/s | att ″ | whole pos m | vel cm/s | att ″ | σ-ratio tracked p/v/a | σ-ratio whole p/v/a | NEES in band tracked / whole | ε0 z rms |"
print(hdr); print("|" + "---|" * 12)
for f, r in rows:
    print(f"| {f} | {len(common)} | {r['tracked_pos']:.3f} | {100 * r['tracked_vel']:.3f} | {r['tracked_att']:.2f} | "
          f"{r['whole_pos']:.2f} | {100 * r['whole_vel']:.2f} | {r['whole_att']:.2f} | "
          f"{r['tracked_pos_ratio']:.3f}/{r['tracked_vel_ratio']:.3f}/{r['tracked_att_ratio']:.3f} | "
          f"{r['whole_pos_ratio']:.3f}/{r['whole_vel_ratio']:.3f}/{r['whole_att_ratio']:.3f} | "
          f"{r['tracked_nees_in_band']:.3f} / {r['whole_nees_in_band']:.3f} | {r['eps_z_rms']:.2f} |"
          + (f" ({r['nonfinite_sigma_epochs']} run-epochs with a non-finite σ left out of the σ-ratio)" if r['nonfinite_sigma_epochs'] else ""))
# paired BET differences (same sensors and truth per k): estimated minus estimated
if len(forms) >= 2:
    a, b = forms[0], forms[1]
    d = np.stack([data[a][k]["err"] - data[b][k]["err"] for k in common])       # = est_b − est_a
    s = np.stack([np.minimum(data[a][k]["sig"], data[b][k]["sig"]) for k in common])
    for g, sl, scale, u in (("pos", slice(0, 3), 1.0, "m"), ("vel", slice(3, 6), 100.0, "cm/s"), ("att", slice(6, 9), AS, "″")):
        mag = np.linalg.norm(d[:, :, sl], axis=2)
        sg = np.linalg.norm(s[:, :, sl], axis=2)
        sg = np.where(np.isfinite(sg), sg, np.inf)
        print(f"paired {b} − {a} BET, {g}: rms {np.sqrt(np.mean(mag ** 2)) * scale:.4g} {u}, max {mag.max() * scale:.4g} {u}, "
              f"max |Δ|/σ {np.max(mag / sg):.4f}")
