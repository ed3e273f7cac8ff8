"""Study: where the BET's per-arc NEES excess of a ``bet montecarlo`` file sits, and how far
the "NEES in band" fraction can fall for an exactly consistent estimator (issues 15, 17).

Reads one Monte Carlo file (or, while it is being written, its ``FILE.h5.runs/``) and prints:

1. the per-arc statistics as ``bet montecarlo --json`` computes them
   (:func:`sim.montecarlo.arc_statistics`), and a bootstrap over runs of them;
2. the mean 9-state NEES per time window with its standard error from the run-to-run
   spread (the errors of one run are correlated over the arc, so the spread of the runs'
   arc means, not the epochs' count, sets the error), and the per-axis normalised squared
   errors summed per group (pos / vel / att, 3 each for a consistent estimator);
3. the runs that dominate (arc-mean NEES per run) and the out-of-band spans in time;
4. the error terms' mean z² against what a consistent linear estimator gives *for these
   draws*: with ρ = σ_posterior / σ_prior, E[z² | x] = ρ²·x²/σ_prior² + 1 − ρ² (the draws of
   one seed set can be large or small; this separates that luck from overconfidence);
5. the false-fail rate of the criterion "NEES in band ≥ 0.90" for an estimator that is
   consistent by construction (Monte Carlo of a surrogate): per run, whitened errors
   √a·s + √(1 − a)·w, s one N(0, I₉) draw held over the arc, w white, a the slow share fitted
   to the observed run-to-run spread of the arc-mean NEES (var = 18·a² for 9 states); each
   epoch's mean over N runs is judged against the same χ²(9N)/N 95 % band as the statistic.

    python tests/benchmarks/study_arc_nees.py MC.h5 [--surrogates 200]
"""
import argparse
import glob
import json
import os

import h5py
import numpy as np
from scipy.stats import chi2

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from sim.montecarlo import arc_statistics

TABLE1_SIGMA = {"accel_bias": 10.0, "accel_scale": 100.0, "gyro_bias": 0.022, "gyro_g_sensitive": 0.025,
                "gyro_g2_sensitive": 0.025, "misalignment": 36.0}
"""sts1_nominal's stated 1σ of each term (sensors.platform_imu, Table 1 calibrated), the
units of the run summary's ``terms``."""
GROUPS = {"pos": slice(0, 3), "vel": slice(3, 6), "att": slice(6, 9)}


def _record(h):
    return {"t": h["t"][()], "err": h["bet_error"][()], "sig": h["bet_sigma"][()], "nees": h["bet_nees"][()],
            "tracked": tuple(h.attrs["tracked_s"]), "k": int(h.attrs["k"]), "summary": json.loads(h.attrs["summary_json"])}


def load(path):
    runs = {}
    if os.path.exists(path):
        with h5py.File(path) as h:
            for g in h["montecarlo/runs"].values():
                runs[int(g.attrs["k"])] = _record(g)
    else:
        for p in glob.glob(f"{path}.runs/run-*.h5"):
            with h5py.File(p) as h:
                runs[int(h.attrs["k"])] = _record(h)
    return [runs[k] for k in sorted(runs)]


def on_grid(runs):
    t0 = max(r["t"][0] for r in runs)
    t1 = min(r["t"][-1] for r in runs)
    grid = np.arange(np.ceil(t0 - 1e-6), np.floor(t1 + 1e-6) + 1.0)
    idx = [np.searchsorted(r["t"], grid) for r in runs]
    err = np.stack([r["err"][i] for r, i in zip(runs, idx)])
    sig = np.stack([r["sig"][i] for r, i in zip(runs, idx)])
    nees = np.stack([r["nees"][i] for r, i in zip(runs, idx)])
    tracked = np.stack([(grid >= r["tracked"][0]) & (grid <= r["tracked"][1]) for r in runs])
    return grid, err, sig, nees, tracked


def in_band(nees, mask):
    """The statistic's ``nees_in_band_fraction`` and ``nees_mean`` (as arc_statistics)."""
    count = mask.sum(axis=0)
    used = count > 0
    mean = np.where(mask, nees, 0.0).sum(axis=0)[used] / count[used]
    lo = chi2.ppf(0.025, 9 * count[used]) / count[used]
    hi = chi2.ppf(0.975, 9 * count[used]) / count[used]
    return float(np.mean((mean >= lo) & (mean <= hi))), float(nees[mask].mean())


def surrogate(n_runs, n_epochs, slow_share, repeats, rng):
    """In-band fractions and arc means of an exactly consistent estimator (module docstring, 5)."""
    lo, hi = chi2.ppf([0.025, 0.975], 9 * n_runs) / n_runs
    a = np.sqrt(slow_share)
    b = np.sqrt(1.0 - slow_share)
    frac, means = [], []
    for _ in range(repeats):
        s = rng.standard_normal((n_runs, 9))
        n = np.empty((n_epochs, n_runs))
        for e in range(n_epochs):                       # one epoch at a time: little memory
            n[e] = ((a * s + b * rng.standard_normal((n_runs, 9))) ** 2).sum(axis=1)
        mean = n.mean(axis=1)
        frac.append(np.mean((mean >= lo) & (mean <= hi)))
        means.append(n.mean())
    return np.array(frac), np.array(means)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mc")
    ap.add_argument("--surrogates", type=int, default=200)
    ap.add_argument("--bootstrap", type=int, default=400)
    args = ap.parse_args()
    runs = load(args.mc)
    grid, err, sig, nees, tracked = on_grid(runs)
    N = len(runs)
    rng = np.random.default_rng(0)
    print(f"N = {N} runs, {len(grid)} epochs; tracked arc {runs[0]['tracked']} (run 0)")

    print("\n1. per arc (sim.montecarlo.arc_statistics) and a bootstrap over runs (5 / 50 / 95 %)")
    for arc, mask in (("tracked", tracked), ("untracked", ~tracked)):
        st = arc_statistics(err, sig, nees, mask)
        boot = np.array([in_band(nees[i], mask[i]) for i in (rng.integers(0, N, N) for _ in range(args.bootstrap))])
        print(f"  {arc:9s} σ-ratio " + " / ".join(f"{st['sigma_ratio'][g]:.3f}" for g in GROUPS)
              + f"  NEES in band {st['nees_in_band_fraction']:.3f}  mean {st['nees_mean']:.2f}"
              + f"  | bootstrap in band {np.percentile(boot[:, 0], [5, 50, 95]).round(3)}"
              + f" mean {np.percentile(boot[:, 1], [5, 50, 95]).round(2)}")

    print("\n2. per window: mean NEES ± s.e. (run spread); Σ(e/σ)² per group ± s.e. (3 each if consistent)")
    z2 = (err / sig) ** 2
    t_acq = float(np.nanmedian([r["tracked"][0] for r in runs]))
    edges = [grid[0], 700, 1000, 1200, t_acq, t_acq + 100, t_acq + 250, 1800, 2000, grid[-1] + 1]
    for a, b in zip(edges[:-1], edges[1:]):
        m = (grid >= a) & (grid < b)
        if not m.any():
            continue
        per_run = nees[:, m].mean(axis=1)
        groups = [z2[:, m][..., sl].sum(-1).mean(axis=1) for sl in GROUPS.values()]
        print(f"  {a:6.0f}–{b:6.0f} s  NEES {per_run.mean():5.2f} ± {per_run.std(ddof=1) / np.sqrt(N):.2f}   "
              + "  ".join(f"{g} {x.mean():.2f} ± {x.std(ddof=1) / np.sqrt(N):.2f}" for g, x in zip(GROUPS, groups)))

    print("\n3. runs and spans")
    for arc, mask in (("tracked", tracked), ("untracked", ~tracked)):
        per_run = np.array([nees[i][mask[i]].mean() for i in range(N)])
        order = np.argsort(per_run)[::-1]
        rest = [np.delete(per_run, order[:k]).mean() for k in (1, 2, 5)]
        print(f"  {arc:9s} arc-mean NEES per run: sd {per_run.std(ddof=1):.2f} (χ²(9) held over the arc: 4.24); "
              f"largest (run k, NEES) {[(runs[i]['k'], round(float(per_run[i]), 1)) for i in order[:4]]}; mean without the top 1 / 2 / 5: {np.round(rest, 2)}")
    mask = ~tracked
    count = mask.sum(axis=0)
    used = count > 0
    mean = np.where(mask, nees, 0.0).sum(axis=0) / np.maximum(count, 1)
    lo = chi2.ppf(0.025, 9 * np.maximum(count, 1)) / np.maximum(count, 1)
    hi = chi2.ppf(0.975, 9 * np.maximum(count, 1)) / np.maximum(count, 1)
    out = used & ((mean < lo) | (mean > hi))
    edges_out = np.flatnonzero(np.diff(np.r_[0, out.astype(int), 0]))
    spans = [(grid[s], grid[e - 1], "high" if mean[s] > hi[s] else "low") for s, e in zip(edges_out[::2], edges_out[1::2])]
    print(f"  untracked out-of-band epochs: {int(out.sum())} of {int(used.sum())}, spans {[(int(a), int(b), w) for a, b, w in spans][:12]}")

    print("\n4. error terms: mean z² observed, and expected for these draws (module docstring, 4); s.e. ≈ √(2/N) = "
          f"{np.sqrt(2 / N):.2f}")
    for name, s0 in TABLE1_SIGMA.items():
        blocks = [r["summary"]["terms"].get(name) for r in runs]
        if not all(blocks):
            continue
        x = np.array([b["true"] for b in blocks]) / s0
        z = np.array([b["z"] for b in blocks])
        rho = np.array([b["sigma"] for b in blocks]).mean(axis=0) / s0
        expected = rho ** 2 * (x ** 2).mean(axis=0) + 1.0 - rho ** 2
        print(f"  {name:18s} σ_post/σ_prior {np.round(rho, 2)}  z² {np.round((z ** 2).mean(axis=0), 2)}  "
              f"expected {np.round(expected, 2)}")

    print("\n5. the criterion for an exactly consistent estimator (module docstring, 5)")
    for arc, mask in (("tracked", tracked), ("untracked", ~tracked)):
        per_run = np.array([nees[i][mask[i]].mean() for i in range(N)])
        share = float(min(per_run.std(ddof=1) / np.sqrt(18.0), 0.999))
        frac, means = surrogate(N, int(mask.any(axis=0).sum()), share, args.surrogates, rng)
        observed_frac, observed_mean = in_band(nees, mask)
        print(f"  {arc:9s} slow share a = {share:.2f}: in band mean {frac.mean():.3f}, P(< 0.90) = {np.mean(frac < 0.90):.3f}, "
              f"P(≤ observed {observed_frac:.3f}) = {np.mean(frac <= observed_frac):.3f}; arc mean sd {means.std():.3f}, "
              f"P(≥ observed {observed_mean:.2f}) = {np.mean(means >= observed_mean):.3f}")


if __name__ == "__main__":
    main()
