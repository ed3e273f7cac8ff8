"""Issue 21: the study commands (montecarlo, sweep, report, score, regress) never delete or
replace what a user owns, refuse every bad input in one line (exit 2), and never merge runs
of another study. Real JSBSim (a 2-minute entry), real dask LocalCluster, real HDF5 files;
each test feeds the reproduction of the issue."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from estimator.errors import InputError
from sim.cli import main
from sim.montecarlo import run_seed

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "scenarios" / "sts1_nominal.yaml")
SHORT = ["--set", "truth.end.time_s=570", "--set", "sensors.tracking.start_s=455", "--set",
         "sensors.tracking.stations=[{name: WAKE, latitude_deg: 21.8, longitude_deg: 170.5, altitude_m: 10.0}]"]
"""The first 2 minutes of the sts1 entry, tracked by one station under the ground track."""


def digests(folder: Path) -> dict:
    """Every file under ``folder`` (relative path → sha256), folders included as None."""
    out = {}
    for p in sorted(Path(folder).rglob("*")):
        out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else None
    return out


def fails(capsys, argv, *needles) -> str:
    """``main(argv)`` exits 2 with one ``bet: error:`` line holding every needle, no traceback."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("bet: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert str(needle) in err, (needle, err)
    return err


def mc_args(out, n=2, *extra):
    return ["montecarlo", SCENARIO, *SHORT, "-n", str(n), "-o", str(out), "--workers", "2", "--no-progress", *extra]


@pytest.fixture(scope="module")
def mc(tmp_path_factory):
    """A finished 2-run Monte Carlo of the short entry."""
    out = tmp_path_factory.mktemp("mc") / "mc.h5"
    assert main(mc_args(out)) == 0
    return out


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "sw.h5"
    argv = ["sweep", SCENARIO, *SHORT, "--param", "sensors.tracking.range_sigma_m=5,10", "-o", str(out),
            "--workers", "2", "--no-progress", "--json"]
    proc = subprocess.run([sys.executable, "-m", "sim.cli", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, argv, json.loads(proc.stdout)


def run_file(folder: Path, record_group: h5py.Group, k: int) -> Path:
    """A run file ``run-<k>.h5`` holding ``record_group``'s run (copied with h5py)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"run-{k}.h5"
    with h5py.File(path, "w") as f:
        for key, value in record_group.attrs.items():
            f.attrs[key] = value
        for name in record_group:
            record_group.copy(name, f)
    return path


# ------------------------------------------------------------------ 1. report folders

def test_report_into_a_folder_holding_other_files_is_refused_and_nothing_is_touched(mc, tmp_path, capsys):
    """`mkdir v && cp mc.h5 v/ && echo x > v/notes.txt && bet report v/mc.h5 -o v`."""
    v = tmp_path / "v"
    v.mkdir()
    shutil.copy(mc, v / "mc.h5")
    (v / "notes.txt").write_text("x\n")
    before = digests(v)
    fails(capsys, ["report", v / "mc.h5", "-o", v], str(v), "notes.txt", "--force")
    assert digests(v) == before


def test_report_with_force_adds_its_files_beside_the_others(mc, tmp_path, capsys):
    v = tmp_path / "v"
    v.mkdir()
    shutil.copy(mc, v / "mc.h5")
    (v / "notes.txt").write_text("x\n")
    (v / "sub").mkdir()
    (v / "sub" / "keep.dat").write_bytes(b"\0\1")
    before = digests(v)
    assert main(["report", str(v / "mc.h5"), "-o", str(v), "--force"]) == 0
    after = digests(v)
    assert {k: after[k] for k in before} == before                     # every file byte-identical
    assert set(after) - set(before) == {"index.html", "mc_envelopes.png", "mc_nees.png"}
    # a second report replaces only its own files (no --force needed now? the folder still
    # holds foreign files: refused without --force, kept with it)
    fails(capsys, ["report", v / "mc.h5", "-o", v], "notes.txt")
    assert main(["report", str(v / "mc.h5"), "-o", str(v), "--force"]) == 0
    assert {k: digests(v)[k] for k in before} == before


def test_report_replaces_its_own_earlier_report_and_removes_only_its_own_files(mc, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["report", str(mc), "-o", str(out)]) == 0
    assert main(["report", str(mc), "-o", str(out)]) == 0            # its own folder: no --force
    (out / "mine.txt").write_text("a user's file")
    fails(capsys, ["report", mc, "-o", out], "mine.txt")
    assert (out / "mine.txt").read_text() == "a user's file"


def test_report_of_an_earlier_version_is_recognised_as_its_own(mc, tmp_path, capsys):
    """A report folder written before its index.html listed its files (no <meta>): its
    index.html and the PNGs the page shows are the report's; anything else is not."""
    import re
    out = tmp_path / "r"
    assert main(["report", str(mc), "-o", str(out)]) == 0
    page = out / "index.html"
    page.write_text(re.sub(r'<meta name="bet-report-files"[^>]*>\n?', "", page.read_text()))
    assert main(["report", str(mc), "-o", str(out)]) == 0
    page.write_text(re.sub(r'<meta name="bet-report-files"[^>]*>\n?', "", page.read_text()))
    (out / "data.csv").write_text("1,2\n")
    fails(capsys, ["report", mc, "-o", out], "data.csv")


@pytest.mark.parametrize("where", [".", ".."])
def test_report_to_dot_and_dotdot_is_one_line(where, mc, tmp_path, monkeypatch, capsys):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (work / "x.txt").write_text("x")
    (tmp_path / "a" / "y.txt").write_text("y")
    monkeypatch.chdir(work)
    before = digests(tmp_path)
    fails(capsys, ["report", mc, "-o", where], "holds files that are not this report's")
    assert digests(tmp_path) == before


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(names=st.lists(st.text(st.characters(codec="utf-8", exclude_characters="/\0"), min_size=1, max_size=12)
                      .filter(lambda s: s not in (".", "..")), min_size=1, max_size=6, unique=True))
def test_any_foreign_file_makes_the_folder_refused(names, tmp_path_factory):
    """Property: a folder holding any file the report did not write is refused (before any
    work), whatever its name — index.html and the figure names included."""
    from sim.output_safety import check_report_folder
    folder = tmp_path_factory.mktemp("f")
    for name in names:
        try:
            (folder / name).write_bytes(name.encode())
        except OSError:                      # a name the file system refuses (too long …)
            return
    before = digests(folder)
    with pytest.raises(InputError, match="holds files that are not this report's"):
        check_report_folder(folder, force=False)
    check_report_folder(folder, force=True)
    assert digests(folder) == before


# ------------------------------------------------------------------ 2. Monte Carlo files

def test_smaller_n_than_a_finished_file_is_refused(mc, capsys):
    before = mc.read_bytes()
    fails(capsys, mc_args(mc, 1), "holds 2 finished runs", "-n 1", "--force")
    assert mc.read_bytes() == before


def test_run_k_never_replaces_a_finished_montecarlo(mc, capsys):
    """`--run 0 -o FINISHED_MC.h5`."""
    before = mc.read_bytes()
    fails(capsys, ["montecarlo", SCENARIO, *SHORT, "--run", "0", "-o", mc], "bet-montecarlo-1", "--force")
    err = fails(capsys, ["run", SCENARIO, *SHORT, "-o", mc], "bet-montecarlo-1")
    assert "--force" not in err                 # bet run has no --force to offer
    assert mc.read_bytes() == before


@pytest.mark.parametrize("stage", ["truth", "sense", "preprocess", "estimate"])
def test_a_stage_output_never_replaces_a_finished_montecarlo(mc, tmp_path, stage, capsys):
    """`bet truth|sense|preprocess|estimate … -o FINISHED_MC.h5`: refused before any work
    (those commands have no --force, so the line does not offer one)."""
    before = mc.read_bytes()
    source = tmp_path / "any.h5"          # never read: the output is checked first
    source.write_bytes(b"")
    argv = {"truth": ["truth", SCENARIO, "-o", mc],
            "sense": ["sense", SCENARIO, source, "-o", mc],
            "preprocess": ["preprocess", source, "-o", mc],
            "estimate": ["estimate", source, "-o", mc]}[stage]
    err = fails(capsys, argv, "bet-montecarlo-1", "choose another output")
    assert "--force" not in err
    assert mc.read_bytes() == before


def test_stored_seeds_are_checked_when_identity_yaml_is_gone(mc, tmp_path, capsys):
    """Runs of seed 1 in a run folder without identity.yaml, then `--set seed=7`: refused."""
    out = tmp_path / "seed7.h5"
    with h5py.File(mc, "r") as f:
        run_file(out.with_name(out.name + ".runs"), f["montecarlo/runs/0"], 0)
    before = digests(tmp_path)
    fails(capsys, [*mc_args(out), "--set", "seed=7"], "run 0 was made with seed", str(run_seed(1, 0)),
          str(run_seed(7, 0)))
    assert digests(tmp_path) == before


@pytest.mark.parametrize("damage, dataset", [
    (lambda f: f["bet_error"].__setitem__((3, 1), np.nan), "bet_error"),
    (lambda f: f["filter_nees"].__setitem__(0, np.inf), "filter_nees"),
    (lambda f: (f.__delitem__("t"), f.create_dataset("t", data=5.0)), "dataset t"),
    (lambda f: (f.__delitem__("bet_sigma"), f.create_dataset("bet_sigma", data=np.ones((4, 9)))), "bet_sigma"),
])
def test_a_damaged_run_file_is_refused_naming_file_and_dataset(damage, dataset, mc, tmp_path, capsys):
    out = tmp_path / "m.h5"
    runs = out.with_name(out.name + ".runs")
    with h5py.File(mc, "r") as f:
        path = run_file(runs, f["montecarlo/runs/0"], 0)
    (runs / "identity.yaml").write_text(h5py.File(mc, "r").attrs["scenario_yaml"])
    with h5py.File(path, "a") as f:
        damage(f)
    before = digests(tmp_path)
    fails(capsys, mc_args(out), str(path), dataset)
    assert digests(tmp_path) == before


@pytest.mark.parametrize("make", ["not_utf8", "folder"])
def test_identity_yaml_not_utf8_or_a_folder(make, tmp_path, capsys):
    out = tmp_path / "m.h5"
    runs = out.with_name(out.name + ".runs")
    runs.mkdir()
    if make == "folder":
        (runs / "identity.yaml").mkdir()
    else:
        (runs / "identity.yaml").write_bytes(b"\xff\xfe\x00name")
    before = digests(tmp_path)
    fails(capsys, mc_args(out), "identity.yaml", "not UTF-8" if make == "not_utf8" else "not a file")
    assert digests(tmp_path) == before


def test_run_folder_that_is_a_regular_file(tmp_path, capsys):
    out = tmp_path / "m.h5"
    (tmp_path / "m.h5.runs").write_text("mine")
    fails(capsys, mc_args(out), "m.h5.runs", "is a file")
    assert (tmp_path / "m.h5.runs").read_text() == "mine" and not out.exists()


def test_second_writer_of_one_output_is_refused(tmp_path, capsys):
    """A lock held by another live process (real flock): refused at once, nothing written;
    once that process is gone the output is free again."""
    out = tmp_path / "m.h5"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from pathlib import Path; "
                               "from sim.output_safety import OutputLock\n"
                               f"with OutputLock(Path({str(out)!r})):\n print('held', flush=True); time.sleep(60)"],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        start = time.monotonic()
        fails(capsys, mc_args(out), "another bet process", f"pid {holder.pid}")
        assert time.monotonic() - start < 10
        assert sorted(p.name for p in tmp_path.iterdir()) == ["m.h5.lock"]
    finally:
        holder.kill()
        holder.wait()
    from sim.output_safety import OutputLock
    with OutputLock(out):                   # the killed holder's file is not a lock any more
        pass
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ 3. sweeps

def test_an_identical_finished_sweep_can_be_rerun(sweep_file):
    out, argv, first = sweep_file
    proc = subprocess.run([sys.executable, "-m", "sim.cli", *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    again = json.loads(proc.stdout)
    assert again["timing"]["resumed_runs"] == 6
    assert again["points"] == first["points"]


@pytest.mark.parametrize("extra, needle", [
    (["--param", "estimate.formulation=hybrid,classical"], "sets this itself"),
    (["--param", "sensors.tracking.range_sigma_m=5,10", "-n", "0"], "-n 0"),
    (["--param", "sensors.tracking.range_sigma_m=5,10", "--workers", "0"], "--workers 0"),
    (["--param", "sensors.tracking.range_sigma_m=5,10", "--workers", "-3"], "--workers -3"),
    (["--param", "sensors.tracking.range_sigma_m=5,10,5.0"], "the values 5 and 5.0 give the same scenario"),
    (["--param", "sensors.tracking.stations.7.range_bias_m=1,2"], "--param sensors.tracking.stations.7"),
    (["--param", "sensors.tracking.range_sigma_m=[" + ",".join(map(str, range(1, 40000))) + "]"], "limit"),
])
def test_bad_sweeps_fail_at_once(extra, needle, tmp_path, capsys):
    start = time.monotonic()
    err = fails(capsys, ["sweep", SCENARIO, *SHORT, *extra, "-o", tmp_path / "s.h5", "--no-progress"], needle)
    assert "--set" not in err.split("yaml: ", 1)[1]
    assert time.monotonic() - start < 10
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ 5. worker-side failures

def test_a_failed_run_is_one_line_naming_the_run(tmp_path):
    """`--set sensors.tracking.stations=[]`: every run has no estimate; one line naming the
    run and its seed, no dask "Compute Failed" log, no dashboard port warning."""
    proc = subprocess.run([sys.executable, "-m", "sim.cli", *mc_args(tmp_path / "m.h5"), "--set",
                           "sensors.tracking.stations=[]"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1, proc.stderr
    assert err[0].startswith("bet: error: ") and "no tracking measurement" in err[0]
    k = int(err[0].split(": run ", 1)[1].split()[0])
    assert f"seed {run_seed(1, k)}" in err[0] and f"--run {k}" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_a_failed_sweep_point_names_the_point(tmp_path):
    """`--param truth.entry_interface.flight_path_deg=-1.2,5` on a flight to 3 km: the
    steep entry never reaches the end condition as flown; the error names the point."""
    proc = subprocess.run([sys.executable, "-m", "sim.cli", "sweep", SCENARIO, *SHORT, "--set",
                           "truth.end.max_time_s=600", "--param", "truth.entry_interface.flight_path_deg=-1.2,-20",
                           "-o", str(tmp_path / "s.h5"), "--no-progress"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1, proc.stderr
    assert "point truth.entry_interface.flight_path_deg=-20" in err[0] and "Traceback" not in proc.stderr
    assert "Port 8787" not in proc.stderr and "Compute Failed" not in proc.stderr


# ------------------------------------------------------------------ 6. damaged files

@pytest.mark.parametrize("value, needle", [("abc", "not numeric"), (np.nan, "not finite"), (5.0, "±1 s")])
def test_root_attribute_dut1_s(value, needle, mc, tmp_path, capsys):
    src = tmp_path / "run.h5"
    assert main(["run", SCENARIO, *SHORT, "-o", str(src)]) == 0
    with h5py.File(src, "a") as f:
        f.attrs["dut1_s"] = value
    capsys.readouterr()
    fails(capsys, ["estimate", src, "-o", tmp_path / "e.h5"], str(src), "dut1_s", needle)
    with h5py.File(src, "a") as f:
        f.attrs["dut1_s"] = 0.0
        f["tracking/stations/lat"][0] = np.nan
    fails(capsys, ["estimate", src, "-o", tmp_path / "e.h5"], str(src), "/tracking/stations/lat")
    assert not (tmp_path / "e.h5").exists()


@pytest.mark.parametrize("body, needle", [
    ({"scenario": "x"}, "metrics: missing"), ({"metrics": {"bet.pos_rms_m": "12"}}, "metrics.bet.pos_rms_m"),
    ([], "not list"), ({"metrics": {}, "rtol": {"a": -1}}, "rtol.a"),
])
def test_damaged_regression_reference(body, needle, tmp_path):
    from sim.regress import check_reference
    with pytest.raises(InputError, match=needle.replace(".", r"\.")):
        check_reference(body, tmp_path / "r.json")


def test_report_of_a_monte_carlo_with_nan_statistics_or_no_runs(mc, tmp_path, capsys):
    for name, damage in (("nan", lambda f: f["montecarlo/statistics/bet_rms_error_pos"].__setitem__(0, np.nan)),
                         ("zero", lambda f: f.attrs.__setitem__("runs", 0))):
        bad = tmp_path / f"{name}.h5"
        shutil.copy(mc, bad)
        with h5py.File(bad, "a") as f:
            damage(f)
        fails(capsys, ["report", bad, "-o", tmp_path / f"r{name}"], str(bad))
        assert not (tmp_path / f"r{name}").exists()


# ------------------------------------------------------------------ 7. limits

@pytest.mark.parametrize("extra, needle", [
    (["-n", "1000000000"], "limit of 100,000"),
    (["--set", "seed=" + "9" * 5000], "--set seed"),
    (["--set", "seed=" + "9" * 30], "seed"),
    (["--set", "name=" + "a" * 100_000], "name"),
])
def test_limits_are_one_line(extra, needle, tmp_path, capsys):
    err = fails(capsys, [*mc_args(tmp_path / "m.h5"), *extra], needle)
    assert len(err) < 400
    assert list(tmp_path.iterdir()) == []


def test_file_size_limit_is_one_line(tmp_path):
    """`ulimit -f` (RLIMIT_FSIZE) on the output write: one line, exit 2, no temporary file."""
    code = ("import resource, sys; from sim.cli import main; "
            "resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000)); "
            f"sys.exit(main(['run', {SCENARIO!r}, *{SHORT!r}, '-o', {str(tmp_path / 'r.h5')!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and err[0].startswith("bet: error: "), proc.stderr
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ 8. devices

def test_devices_and_fifos_are_never_replaced(mc, tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for argv in (["run", SCENARIO, *SHORT, "-o", "/dev/null"], mc_args(fifo), mc_args("/dev/null"),
                 ["montecarlo", SCENARIO, *SHORT, "--run", "0", "-o", fifo], ["report", mc, "-o", fifo],
                 ["truth", SCENARIO, *SHORT, "-o", fifo]):
        fails(capsys, argv, "device" if "/dev/null" in map(str, argv) else "FIFO", "never replaced")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode) and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


# ------------------------------------------------------------------ 9. silent acceptance

def test_score_against_another_scenarios_truth_is_refused(tmp_path, capsys):
    run = tmp_path / "run.h5"
    other = tmp_path / "other.h5"
    assert main(["run", SCENARIO, *SHORT, "-o", str(run)]) == 0
    assert main(["truth", SCENARIO, *SHORT, "--set", "truth.entry_interface.heading_deg=70", "-o", str(other)]) == 0
    capsys.readouterr()
    fails(capsys, ["score", run, "--truth", other], str(run), "truth.entry_interface.heading_deg")
    assert main(["score", str(run), "--truth", str(run)]) == 0


def test_tracking_outside_the_span_is_reported(tmp_path, capsys):
    run = tmp_path / "run.h5"
    assert main(["run", SCENARIO, *SHORT, "-o", str(run)]) == 0
    with h5py.File(run, "a") as f:
        f["tracking/t"][-1] = 9999.0
    capsys.readouterr()
    assert main(["estimate", str(run), "-o", str(tmp_path / "e.h5")]) == 0
    err = capsys.readouterr().err
    assert "bet: warning:" in err and "1 row(s) outside the strapdown span" in err and "9999.000" in err


# ------------------------------------------------------------------ 10. messages

@pytest.mark.parametrize("argv, needle", [
    (["montecarlo"], "the following arguments are required: scenario"),
    (["montecarlo", SCENARIO, "-n", "x"], "argument -n: invalid int value: 'x'"),
    (["nosuch"], "invalid choice: 'nosuch'"),
    (["sweep", SCENARIO, "--workers", "2", "--scheduler", "tcp://h:1"], "not allowed with argument"),
])
def test_argparse_errors_are_one_line(argv, needle):
    proc = subprocess.run([sys.executable, "-m", "sim.cli", *argv], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1 and err[0].startswith("bet: error: ") and needle in err[0], err


def test_messages_of_data_files_carry_the_file(tmp_path, capsys):
    """`initial_state:` and `epoch_utc:` messages of bet estimate start with the file."""
    run = tmp_path / "run.h5"
    assert main(["run", SCENARIO, *SHORT, "-o", str(run)]) == 0
    with h5py.File(run, "a") as f:
        f.attrs["epoch_utc"] = "not a time"
    capsys.readouterr()
    fails(capsys, ["estimate", run, "-o", tmp_path / "e.h5"], f"bet: error: {run}: epoch_utc")


# ------------------------------------------------------------------ 9. a second interrupt

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_second_interrupt_during_shutdown_still_exits_130(sig, tmp_path):
    out = tmp_path / "m.h5"
    # a background job of a non-interactive shell inherits SIGINT ignored (as bet then
    # keeps it, rightly): restore it, or the SIGINT case runs the study to its end, exit 0
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", *mc_args(out, 8)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    runs = out.with_name(out.name + ".runs")
    end = time.monotonic() + 300
    while not list(runs.glob("run-*.h5")) and time.monotonic() < end:
        time.sleep(0.1)
    proc.send_signal(sig)
    time.sleep(0.3)
    proc.send_signal(sig)                         # while the cluster shuts down
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "bet: interrupted", err
    assert not out.exists() and list(tmp_path.glob("**/*.tmp")) == [] and not (tmp_path / "m.h5.lock").exists()


def test_regress_update_into_an_unwritable_folder_fails_before_the_run(monkeypatch, capsys):
    """The reference folder cannot be written (here: under /proc, read-only even for root):
    refused at once, before any case is computed."""
    import sim.regress
    monkeypatch.setattr(sim.regress, "REFERENCES", Path("/proc/self/bet-references"))
    start = time.monotonic()
    code = main(["regress", "sts1_nominal", "--update"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not writable" in err[0] and "/proc/self/bet-references" in err[0], err
    assert time.monotonic() - start < 5

