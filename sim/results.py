"""Results files: one HDF5 file per run, every stage a group (layout in README.md)."""

from __future__ import annotations

import contextlib
from pathlib import Path

import h5py

from estimator.h5store import atomic_h5

FORMAT_VERSION = 1


@contextlib.contextmanager
def results_file(path: str | Path, scenario, mode: str = "w"):
    """Open a results file for atomic writing, stamped with the scenario.

    Root attributes: ``epoch_utc`` (time origin t = 0), ``dut1_s`` (UT1 − UTC), ``scenario`` (name), ``seed``,
    ``scenario_yaml`` (the resolved scenario text), ``format_version``.
    """
    with atomic_h5(path, mode) as f:
        stamp(f, scenario)
        yield f


def stamp(f: h5py.File, scenario) -> None:
    """Write the scenario's identity into a file's root attributes."""
    f.attrs["epoch_utc"] = scenario.epoch_utc
    f.attrs["dut1_s"] = scenario.dut1_s
    f.attrs["scenario"] = scenario.name
    f.attrs["seed"] = scenario.seed
    f.attrs["scenario_yaml"] = scenario.to_yaml()
    f.attrs["format_version"] = FORMAT_VERSION
