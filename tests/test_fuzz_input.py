"""Property-based bad input (issue 11, item 6): ``bet validate`` with generated ``--set``
overrides and ``bet preprocess`` on generated damaged HDF5 sensor files.

Asserted for every example: exit 0 or 2, never an exception out of ``main`` (a traceback),
one stderr line on 2, no output (nor temporary) file on 2, the inputs unchanged. Each
example is cheap (no JSBSim flight per example): the sensors file is a real 60-s sts1
flight, sensed once per module.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir

from sim.cli import main
from sim.results import results_file
from sim.scenario import load_scenario
from sim.sensors import sense
from sim.truth import fly
from conftest import STS1_NOMINAL

set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "bet-hypothesis")   # no .hypothesis/ in the work tree

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _call(argv) -> tuple[int, list[str]]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main([str(a) for a in argv])
    return code, err.getvalue().splitlines()


# ------------------------------------------------------------------ scenario overrides

def _leaves(node, prefix=""):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, f"{prefix}{k}.")
    elif isinstance(node, list) and node and isinstance(node[0], dict):
        for i, v in enumerate(node):
            yield from _leaves(v, f"{prefix}{i}.")
    else:
        yield prefix.rstrip(".")


KEYS = sorted(set(_leaves(yaml.safe_load(load_scenario(STS1_NOMINAL).to_yaml())))) + [
    "truth", "sensors.tracking.stations", "truth.end", "nonsense", "truth.entry_interface.colour",
    "sensors.tracking.stations[1].range_bias_m", "sensors.tracking.stations[9].name", "a..b", ""]
TEXTS = [".nan", ".inf", "-.inf", "nan", "inf", "1e-7", "1e9", "-1", "0", "1", "0.5", "3000", "null", "~",
         "''", "yes", "[1, 2]", "[.nan, 0, 0]", "[[1, 2]]", "{a: 1}", "{1: 2}", "1995-07-01T17:42:30",
         "1995-07-01", "[", "{", ": :", "'unterminated", "!!python/object:os.system", "\t", "&a [*a]"]
VALUES = st.one_of(st.sampled_from(TEXTS),
                   st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.integers(-10**12, 10**12).map(str),
                   st.text(max_size=12))


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=3))
def test_validate_with_generated_overrides(overrides):
    before = _digest(STS1_NOMINAL)
    argv = ["validate", STS1_NOMINAL]
    for key, text in overrides:
        argv += ["--set", f"{key}={text}"]
    code, err = _call(argv)
    event(f"exit {code}")
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert len(err) == 1 and err[0].startswith("bet: error: "), (argv, err)
    assert _digest(STS1_NOMINAL) == before


# ------------------------------------------------------------------ damaged sensor files

@pytest.fixture(scope="module")
def small_sensors(tmp_path_factory):
    """A real sensors file of the first 60 s of the sts1 entry (3 units, 1 Hz)."""
    scenario = load_scenario(STS1_NOMINAL, ["truth.end.time_s=510"])
    path = tmp_path_factory.mktemp("fuzz") / "sensors.h5"
    with results_file(path, scenario) as f:
        sense(scenario, fly(scenario)).to_h5(f)
    return path


DATASETS = ["t", "v_m50", "q_body_platform", "valid", "C_platform_m50"]


def _damage(f: h5py.File, kind: str, unit: int, name: str, index: int, value: float):
    g = f[f"imu/{unit}"]
    ds = g[name]
    data = ds[()]
    n = len(data) if data.ndim else 1
    i = index % n
    if kind == "missing":
        del g[name]
    elif kind == "nan":
        if data.dtype.kind == "f":
            data.reshape(n, -1)[i, 0] = value
        del g[name]
        g[name] = data
    elif kind == "truncate":
        del g[name]
        g[name] = data[: i]
    elif kind == "dtype":
        del g[name]
        g[name] = np.asarray(data).astype("S8") if value > 0 else np.zeros(data.shape, np.complex64)
    elif kind == "shape":
        del g[name]
        g[name] = np.stack([data, data], -1) if value > 0 else np.ravel(data)[:-1]
    elif kind == "order":
        t = g["t"][()]
        j = min(i + 1, len(t) - 1)
        t[i], t[j] = t[j], t[i]
        g["t"][...] = t
    elif kind == "duplicate":
        t = g["t"][()]
        t[i] = t[max(i - 1, 0)]
        g["t"][...] = t
    elif kind == "group":
        f.create_group(f"imu/{name}")
    elif kind == "imu_dataset":
        del f["imu"]
        f["imu"] = np.arange(3.0)
    elif kind == "invalid":
        g["valid"][...] = np.arange(len(g["valid"])) < i


KINDS = ["missing", "nan", "truncate", "dtype", "shape", "order", "duplicate", "group", "imu_dataset",
         "invalid", "file_truncated"]


@FUZZ
@given(damages=st.lists(st.tuples(st.sampled_from(KINDS), st.integers(1, 3), st.sampled_from(DATASETS),
                                  st.integers(0, 80), st.sampled_from([np.nan, np.inf, -np.inf, 1.0, -1.0])),
                        min_size=1, max_size=3),
       flags=st.lists(st.sampled_from([["--start", "nan"], ["--end", "inf"], ["--start", "470"],
                                       ["--end", "460"], ["--end", "1e9"], ["--start=-1e12"], ["--smoothing", "adaptive"], ["--unit", "3"],
                                       ["--selection", "average"], ["--option", "gap_factor=.nan"]]),
                      max_size=2))
def test_preprocess_damaged_sensor_file(small_sensors, tmp_path_factory, damages, flags):
    work = tmp_path_factory.mktemp("case")
    src = work / "sensors.h5"
    shutil.copyfile(small_sensors, src)
    truncate = None
    with h5py.File(src, "a") as f:
        for kind, unit, name, index, value in damages:
            if kind == "file_truncated":
                truncate = index
                continue
            if f"imu/{unit}" in f and isinstance(f[f"imu/{unit}"], h5py.Group) and name in f[f"imu/{unit}"]:
                with contextlib.suppress(IndexError, KeyError, ZeroDivisionError, ValueError, TypeError):
                    _damage(f, kind, unit, name, index, value)     # best effort: a damage may not apply
    if truncate is not None:
        data = src.read_bytes()
        src.write_bytes(data[: len(data) * truncate // 100])
    before = _digest(src)
    out = work / "out" / "strapdown.h5"
    code, err = _call(["preprocess", src, "-o", out] + [a for flag in flags for a in flag])
    event(f"exit {code}")
    assert code in (0, 2), (damages, flags, code, err)
    assert _digest(src) == before
    leftovers = sorted(p.name for p in work.rglob("*") if p.is_file() and p != src and p != out)
    assert leftovers == [], leftovers
    if code == 2:
        assert len(err) == 1 and err[0].startswith("bet: error: "), (damages, flags, err)
        assert not out.exists()
    else:
        assert out.exists()
        assert all(line.startswith("bet: warning: ") for line in err), err
