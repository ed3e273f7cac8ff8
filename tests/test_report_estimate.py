"""`bet figures` on a results file with an estimate: the BET error and residual figures
(real JSBSim truth, real sensors, real estimator, real HDF5, real matplotlib)."""

from __future__ import annotations

import h5py
import matplotlib.image
import numpy as np
import pytest

from estimator.estimate import Estimate
from sim.report import bet_errors_figure, make_figures, residuals_figure
from sim.runner import run
from sim.scenario import Scenario, apply_override

# Outliers at ±30σ exactly, so the filter's gate has rows to reject; range rate too, so
# every residual panel is exercised. Tracking-only changes: the session truth still fits.
OVERRIDES = ("sensors.tracking.outlier_fraction=0.01", "sensors.tracking.outlier_mode=fixed",
             "sensors.tracking.kinds=[range, azimuth, elevation, range_rate]")


@pytest.fixture(scope="module")
def results(sts1_truth, tmp_path_factory):
    scenario, truth = sts1_truth
    data = scenario.model_dump(mode="json")
    for assignment in OVERRIDES:
        apply_override(data, assignment)
    path = tmp_path_factory.mktemp("report") / "r.h5"
    run(Scenario.model_validate(data), path, truth=truth)
    return path


@pytest.fixture(scope="module")
def figures(results, tmp_path_factory):
    outdir = tmp_path_factory.mktemp("figures") / "new" / "dir"
    return outdir, make_figures(results, outdir)


def _formulations(path):
    with h5py.File(path, "r") as f:
        return Estimate.formulations_in(f)


def _aero_formulations(path):
    with h5py.File(path, "r") as f:
        return sorted(f["aero"]) if "aero" in f else []


def test_estimate_figures_are_written_as_readable_pngs(results, figures):
    outdir, paths = figures
    formulations = _formulations(results)
    assert formulations
    expected = [f"fig{i}.png" for i in range(3, 9)]
    for name in formulations:
        expected += [f"bet_errors_{name}.png", f"residuals_{name}.png"]
    for name in _aero_formulations(results):             # issue 19: the aerodynamicist's figures
        expected += [f"aero_{s}_{name}.png" for s in ("coefficients", "errors", "density")]
    assert [p.name for p in paths] == expected
    assert sorted(p.name for p in outdir.iterdir()) == sorted(expected)  # no temporary left over
    for name in formulations:
        for stem in ("bet_errors", "residuals"):
            path = outdir / f"{stem}_{name}.png"
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert path.stat().st_size > 50_000
            image = matplotlib.image.imread(path)
            assert image.shape[0] > 300 and image.shape[1] > 300
            assert image.std() > 0.05  # not blank


def test_residual_figure_shows_every_rejected_row_of_the_file(results):
    with h5py.File(results, "r") as f:
        name = Estimate.formulations_in(f)[0]
        est = Estimate.from_h5(f, name)
        stations = [s.decode() for s in f["tracking/stations/name"][()]]
        rejected_in_file = int(np.sum(~f[f"estimate/{name}/residuals/accepted"][()]))
    assert rejected_in_file > 0  # the outliers were injected to be rejected
    fig = residuals_figure(est, stations)
    kinds = [k for k in ("range", "azimuth", "elevation", "range_rate") if np.any(est.residuals.kind == k)]
    assert len(fig.axes) == len(kinds) == 4
    plotted, noted = 0, 0
    for ax, kind in zip(fig.axes, kinds):
        marks = [c for c in ax.collections if c.get_gid() == f"rejected:{kind}"]
        assert len(marks) == 1
        n = len(marks[0].get_offsets())
        assert n == int(np.sum((est.residuals.kind == kind) & ~est.residuals.accepted))
        plotted += n
        # every marker is inside the axis (outliers clipped to its edge)
        y = np.asarray(marks[0].get_offsets())[:, 1]
        lo, hi = ax.get_ylim()
        assert np.all((y >= lo) & (y <= hi))
        note = next(t.get_text() for t in ax.texts if t.get_gid() == f"note:{kind}")
        noted += int(note.splitlines()[1].split()[0])
        assert ax.get_ylabel().endswith(("m", "mrad", "m/s"))
    assert plotted == noted == rejected_in_file
    assert f"{rejected_in_file} rejected" in fig._suptitle.get_text()
    assert {t.get_text().split(" (")[0] for t in fig.axes[0].get_legend().get_texts()} >= set(stations)


def test_without_truth_the_error_figure_says_so(results, tmp_path):
    flight = tmp_path / "flight.h5"
    flight.write_bytes(results.read_bytes())
    with h5py.File(flight, "a") as f:
        del f["truth"]
    paths = make_figures(flight, tmp_path / "out")
    names = _formulations(flight)
    # issue 18: everything that does not need /truth — Figs. 3–8 from the platform data, then the estimate's
    # and of the aero figures the coefficients against Mach (their errors and the density need the truth)
    assert [p.name for p in paths] == [f"fig{i}.png" for i in range(3, 9)] + \
        [f"{s}_{n}.png" for n in names for s in ("bet_errors", "residuals")] + \
        [f"aero_coefficients_{n}.png" for n in _aero_formulations(flight)]
    assert all(matplotlib.image.imread(p).shape[0] > 300 for p in paths)
    with h5py.File(flight, "r") as f:
        est = Estimate.from_h5(f, names[0])
    fig = bet_errors_figure(est, truth=None)
    assert "no /truth" in fig._suptitle.get_text() and names[0] in fig._suptitle.get_text()
    assert fig.axes[0].get_ylabel() == "Position 3σ, m"
