"""Study: how much of a Monte Carlo's mean NEES is a bias every run shares (issue 17).

A run's 9-state NEES is eᵀP⁻¹e. The Monte Carlo files keep each run's error e and its σ
per axis, not P; P's correlation matrix depends on the trajectory and the told statistics,
not on the draws, so one single-run file of the same scenario (``bet run … -o RUN.h5``)
supplies it. At each chosen epoch every run's error, divided by its own σ, is whitened
with that correlation matrix (eigenvectors U, eigenvalues λ: w = Λ^-½ Uᵀ (e/σ)); the mean
NEES then splits exactly into |mean w|² (the bias common to the runs) and the spread
around it. For N independent consistent runs the common part is 9/N on average. Printed
per epoch, BET (smoothed) and forward filter: NEES, bias and spread parts, the direction
carrying most of the bias (its eigenvalue and its four largest components), and at the
first epoch each state's mean z² (the a-priori draws); and, per epoch, the mean w² of each
whitened direction (1 for a consistent estimator, standard error √(2/N)), the largest named::

    python tests/benchmarks/study_common_bias.py RUN.h5 MC1.h5 [MC2.h5 …] [--epochs 451,600,…]

The runs of several files are pooled (e.g. two seeds). ``--formulation`` picks the
estimate group of the single-run file (default hybrid).
"""
from __future__ import annotations

import argparse

import h5py
import numpy as np

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)

NAMES = [f"{g}{a}" for g in "rvθ" for a in "xyz"]
GROUPS = {"bet": "smoothed", "filter": "filtered"}


def _direction(U: np.ndarray, i: int) -> str:
    """Whitened direction i by its four largest state components."""
    return " ".join(f"{NAMES[j]}{U[j, i]:+.2f}" for j in np.argsort(-np.abs(U[:, i]))[:4])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a single-run file of the scenario (bet run -o RUN.h5): its P")
    ap.add_argument("montecarlo", nargs="+", help="bet montecarlo output files, pooled")
    ap.add_argument("--formulation", default="hybrid")
    ap.add_argument("--epochs", default="451,600,900,1200,1360,1380,1450,1600,2000,2250")
    args = ap.parse_args()
    epochs = [float(x) for x in args.epochs.split(",")]
    with h5py.File(args.run, "r") as f:
        g = f[f"estimate/{args.formulation}"]
        t_run = g["t"][:]
        P = {w: g[f"{grp}/P"][:] for w, grp in GROUPS.items()}
    for w in GROUPS:
        runs = []
        for path in args.montecarlo:
            with h5py.File(path, "r") as f:
                for k, r in f["montecarlo/runs"].items():
                    runs.append((r["t"][:], r[f"{w}_error"][:].astype(float), r[f"{w}_sigma"][:].astype(float)))
        n = len(runs)
        first = np.array([r[1][0] / r[2][0] for r in runs])
        print(f"{w}: {n} runs; mean z² per state at the first epoch (t = {runs[0][0][0]:.0f} s): "
              + " ".join(f"{name} {v:.2f}" for name, v in zip(NAMES, (first ** 2).mean(axis=0))))
        for tt in epochs:
            j = int(np.searchsorted(t_run, tt))
            if j >= len(t_run) or abs(t_run[j] - tt) > 1e-6:
                continue
            d = np.sqrt(np.diag(P[w][j]))
            lam, U = np.linalg.eigh(P[w][j] / np.outer(d, d))
            Z = []
            for t, e, s in runs:
                i = int(np.searchsorted(t, tt))
                if i < len(t) and abs(t[i] - tt) < 1e-6:
                    Z.append(e[i] / s[i])
            Wh = np.array(Z) @ U / np.sqrt(lam)
            m = Wh.mean(axis=0)
            total, bias = float((Wh ** 2).sum(axis=1).mean()), float((m ** 2).sum())
            top = int(np.argmax(m ** 2))
            print(f"  t {tt:.0f} s: NEES {total:.2f} = common bias {bias:.2f} + spread {total - bias:.2f} "
                  f"(sampling alone: {9 / len(Z):.3f}); most bias along λ {lam[top]:.1e} "
                  f"(mean {m[top]:+.2f}): {_direction(U, top)}")
            w2 = (Wh ** 2).mean(axis=0)                    # per direction: χ²₁ mean 1, s.e. √(2/N)
            big = int(np.argmax(w2))
            print(f"      largest mean w² {w2[big]:.2f} (s.e. {np.sqrt(2 / len(Z)):.2f}) along λ {lam[big]:.1e}: "
                  f"{_direction(U, big)}; by ascending λ: " + " ".join(f"{v:.2f}" for v in w2))


if __name__ == "__main__":
    main()
