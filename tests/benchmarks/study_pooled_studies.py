"""Study: several Monte Carlo files of one scenario pooled as one study (e.g. seeds 1 and 2).

    python tests/benchmarks/study_pooled_studies.py MC_SEED1.h5 MC_SEED2.h5 [...]

Reads every run of each finished ``bet montecarlo`` file and prints, for the BET and the
forward filter, the per-arc statistics ``bet montecarlo --json`` reports (σ-ratio p/v/a, NEES
in band, NEES mean ± its runs-as-samples standard error and z), computed by the same
:func:`sim.montecarlo.statistics` over all N runs together. The files must differ only in
``seed`` (their runs are independent draws); runs are re-keyed so that none collides.
"""
import sys

import h5py

import checkout_path  # noqa: F401  (this checkout first on sys.path)
from sim.montecarlo import statistics
from sim.run_store import read_record


def records(paths):
    out = []
    for path in paths:
        with h5py.File(path) as h:
            for key, g in h["montecarlo/runs"].items():
                r = read_record(g, f"{path}:{key}")
                r["k"] = len(out)
                out.append(r)
    return out


def main(paths):
    recs = records(paths)
    s = statistics(recs)["json"]
    print(f"{len(recs)} runs from {len(paths)} files")
    print("| | σ-ratio pos | vel | att | NEES in band | NEES mean ± se (z) |")
    print("|---|---|---|---|---|---|")
    for who, key in (("BET", "arcs"), ("filter", "filter_arcs")):
        for arc, a in s[key].items():
            r = a["sigma_ratio"]
            print(f"| {who} {arc} (N = {len(recs)}) | {r['pos']:.3f} | {r['vel']:.3f} | {r['att']:.3f} | "
                  f"{a['nees_in_band_fraction']:.3f} | {a['nees_mean']:.2f} ± {a['nees_mean_se']:.2f} "
                  f"({a['nees_mean_z']:+.2f}) |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
