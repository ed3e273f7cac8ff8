"""`bet sweep`: a point of one run is `bet run --set KEY=V --set estimate.formulation=F`;
bad --param input is one line, exit 2, nothing written (real dask LocalCluster, real runs)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.cli import main
from sim.sweep import parse_param

SCENARIO = str(Path(__file__).resolve().parents[1] / "scenarios" / "sts1_nominal.yaml")


def test_parse_param_lists_and_vectors():
    assert parse_param("a.b=1,2.5,3") == ("a.b", [1, 2.5, 3])
    assert parse_param("a.b=[[0, 0, 0], [36, 36, 36]]") == ("a.b", [[0, 0, 0], [36, 36, 36]])
    assert parse_param("estimate.formulation=hybrid,classical") == ("estimate.formulation", ["hybrid", "classical"])


def test_a_sweep_point_is_the_single_run(tmp_path, capsys):
    out = tmp_path / "sw.h5"
    assert main(["sweep", SCENARIO, "--param", "sensors.tracking.range_sigma_m=8.0", "-o", str(out),
                 "--workers", "1", "--json", "--no-progress"]) == 0
    point = json.loads(capsys.readouterr().out)["points"][0]
    assert main(["run", SCENARIO, "--set", "sensors.tracking.range_sigma_m=8.0", "--set",
                 "estimate.formulation=classical_no_misalignment", "-o", str(tmp_path / "r.h5"), "--json"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert point["value"] == 8.0
    for key in ("pos_rms_m", "tracked_pos_rms_m", "att_rms_deg", "within_3sigma_fraction"):
        assert point["classical_no_misalignment"][key] == single["bet"][key], key
    # the scenario's drawn ε0 (36″ per axis) is unmodelled without the ε states
    assert point["hybrid"]["tracked_pos_rms_m"] < point["classical_no_misalignment"]["tracked_pos_rms_m"]


@pytest.mark.parametrize("param, needle", [
    ("sensors.platform_imu.no_such=1,2", "no_such"),
    ("sensors.platform_imu.accel_noise_ug=abc,1", "accel_noise_ug"),
    ("sensors.platform_imu.accel_noise_ug=", "no values"),
    ("nonsense", "expected dotted.key"),
])
def test_bad_param_one_line_exit_2_nothing_written(tmp_path, capsys, param, needle):
    assert main(["sweep", SCENARIO, "--param", param, "-o", str(tmp_path / "x.h5"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert list(tmp_path.iterdir()) == []
