"""Study: derived-data errors against truth at downlist rates of 1, 2, 5 and 10 Hz for the
interpolating, adaptive and auto smoothing (sts1_nominal, IMU 2, the sensors' default lever
arm, latency and jitter; whole entry, truth samples at 20 Hz).

    .venv/bin/python tests/benchmarks/study_downlist_rate.py [--modes interpolate,adaptive,auto]

Rows: errors off; quantization and resolver noise only (1 cm/s, 20″ + 12″); Table 1. Each
cell: rate rms °/s, accel rms mg, max |error| in the roll manoeuvres, wall time.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

import checkout_path  # noqa: F401,E402  (this checkout first on sys.path)
from estimator.preprocess import PreprocessOptions, PreprocessWarning, preprocess  # noqa: E402
from test_preprocess import ALL_OFF, _err, _grid, _imu, _manoeuvre  # noqa: E402

QUANTIZATION = dict(ALL_OFF, velocity_quantum_cm_s=1.0, resolver_quantum_arcsec=20.0,
                    resolver_noise_arcsec=12.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", default="interpolate,adaptive,auto")
    parser.add_argument("--rates", default="1,2,5,10")
    args = parser.parse_args(argv)
    from sim.scenario import load_scenario
    from sim.truth import fly
    truth = fly(load_scenario(ROOT / "scenarios" / "sts1_nominal.yaml"))
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))
    warnings.simplefilter("ignore", PreprocessWarning)
    for label, settings in (("errors off", ALL_OFF), ("quantization", QUANTIZATION), ("Table 1", {})):
        for hz in (float(r) for r in args.rates.split(",")):
            rec = _imu(truth, downlist_rate_hz=hz, **settings)[1]
            t = _grid(truth, [rec])
            man = _manoeuvre(t)
            cells = []
            for mode in args.modes.split(","):
                t0 = time.perf_counter()
                sd = preprocess(rec, PreprocessOptions(selection="fixed", smoothing=mode), t=t).strapdown
                wall = time.perf_counter() - t0
                ew, ef = _err(truth, sd)
                cells.append(f"{mode} {rms(ew):.2e} °/s {rms(ef):.3f} mg (rolls max {np.abs(ew[man]).max():.3f} °/s "
                             f"{np.abs(ef[man]).max():.2f} mg, {wall:.1f} s)")
            print(f"{label:12s} {hz:4.0f} Hz | " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
