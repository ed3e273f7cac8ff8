"""Flight data as text tables: a YAML manifest and one CSV per record ↔ our HDF5 layout.

``bet import MANIFEST.yaml -o FILE.h5`` reads the tables into the records of
:mod:`estimator.records` (every contract check of the HDF5 readers, and stricter ones:
a table row is refused, never bridged); ``bet export FILE.h5 -o DIR`` writes
``DIR/manifest.yaml`` and the CSVs it names, floats as ``repr`` (the shortest text that
reads back to the same double), so the round trip is exact. Columns carry their unit in
the name (``t_s``, ``vx_mps``, ``lat_deg``); unit-less quantities (quaternion components,
``valid``, ``station``, ``kind``, ``name``) have fixed names. docs/flight-data.md lists
every table.

Every error is one line ``FILE: row N: column: reason`` (N counts lines, the header is
row 1) or ``MANIFEST: field: reason``.
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimator.errors import InputError
from estimator.records import (MEASUREMENT_UNITS, AcipData, InitialState, PlatformData, Stations,
                               StrapdownData, Tracking)

FORMAT = "bet-tables-1"
UNITS = {"time": {"s": 1.0},
         "velocity": {"mps": 1.0, "fps": 0.3048},
         "rate": {"radps": 1.0, "degps": math.pi / 180.0},
         "accel": {"mps2": 1.0, "fps2": 0.3048},
         "angle": {"rad": 1.0, "deg": math.pi / 180.0},
         "length": {"m": 1.0, "km": 1000.0, "ft": 0.3048},
         "si": {"si": 1.0}}
"""Accepted unit suffixes per dimension and their factor to SI (the export writes SI)."""
QUATERNION_TOLERANCE = 1e-6
"""|‖q‖ − 1| above this is refused (resolver quaternions are unit to rounding)."""


@dataclass(frozen=True)
class Column:
    name: str                  # base name (unit-less names are the full column name)
    dimension: str | None      # key of UNITS, or None: no unit ("number", "int", "bool", "str")
    kind: str = "number"
    required: bool = True


def _cols(names, dimension, **kw):
    return [Column(n, dimension, **kw) for n in names]


QUATERNION = _cols(("qw", "qx", "qy", "qz"), None)
SCHEMAS = {
    "imu": [Column("t", "time"), *QUATERNION, *_cols(("vx", "vy", "vz"), "velocity"),
            Column("valid", None, "bool", required=False)],
    "acip": [Column("t", "time"), *_cols(("wx", "wy", "wz"), "rate"), *_cols(("fx", "fy", "fz"), "accel")],
    "tracking": [Column("t", "time"), Column("station", None, "int"), Column("kind", None, "str"),
                 Column("value", "si"), Column("sigma", "si")],
    "stations": [Column("name", None, "str"), Column("lat", "angle"), Column("lon", "angle"),
                 Column("alt", "length")],
    "strapdown": [Column("t", "time"), *_cols(("wx", "wy", "wz"), "rate"), *_cols(("fx", "fy", "fz"), "accel"),
                  Column("in_gap", None, "bool"), Column("unit", None, "int"),
                  *_cols(("qw", "qx", "qy", "qz"), None, required=False),
                  Column("attitude_noise_gain", None, required=False)],
}
"""The columns of each table (``qw…qz`` of strapdown: q_platform_body, optional; so is its
``attitude_noise_gain``)."""


# ------------------------------------------------------------------ the manifest

def _manifest_models():
    from pydantic import BaseModel, ConfigDict, Field

    Vec3 = tuple[float, float, float]
    Mat3 = tuple[Vec3, Vec3, Vec3]

    class Strict(BaseModel):
        model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    class Imu(Strict):
        unit: int = Field(ge=1)
        table: str
        refsmmat: Mat3 = Field(description="C_platform_m50, nominal M50 → platform")
        lever_arm_m: Vec3 = (0.0, 0.0, 0.0)
        velocity_latency_s: float = 0.0

    class Acip(Strict):
        table: str
        lever_arm_m: Vec3 = (0.0, 0.0, 0.0)

    class Track(Strict):
        table: str
        stations: str

    class Strap(Strict):
        table: str
        refsmmat: Mat3 | None = None

    class Initial(Strict):
        t: float
        r_m50: Vec3
        v_m50: Vec3

    class Manifest(Strict):
        format: str = FORMAT
        epoch_utc: str
        dut1_s: float = 0.0
        imu: list[Imu] = []
        acip: Acip | None = None
        tracking: Track | None = None
        strapdown: Strap | None = None
        initial_state: Initial | None = None
        not_exported: list[str] = Field([], description="groups of the source file the export left out")

    return Manifest


def read_manifest(path: Path):
    """The manifest, validated (pydantic); one line naming the field on error."""
    import yaml
    from pydantic import ValidationError
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise InputError(f"{path}: cannot read the manifest ({exc.__class__.__name__})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a YAML mapping (epoch_utc, imu, acip, tracking, …)")
    try:
        manifest = _manifest_models().model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "(manifest)"
        msg = "unknown field" if err["type"] == "extra_forbidden" else err["msg"]
        raise InputError(f"{path}: {loc}: {msg}") from None
    if manifest.format != FORMAT:
        raise InputError(f"{path}: format: {manifest.format!r}, expected {FORMAT!r}")
    from estimator.frames import parse_epoch_utc
    try:
        parse_epoch_utc(manifest.epoch_utc)
    except (InputError, ValueError) as exc:
        raise InputError(f"{path}: epoch_utc: {exc}") from None
    units = [m.unit for m in manifest.imu]
    if len(set(units)) != len(units):
        raise InputError(f"{path}: imu: unit numbers repeat ({units})")
    for i, m in enumerate(manifest.imu):
        _check_rotation(path, f"imu.{i}.refsmmat", m.refsmmat)
    if manifest.strapdown is not None and manifest.strapdown.refsmmat is not None:
        _check_rotation(path, "strapdown.refsmmat", manifest.strapdown.refsmmat)
    if not (manifest.imu or manifest.strapdown or manifest.tracking or manifest.acip):
        raise InputError(f"{path}: no table (imu, acip, tracking or strapdown)")
    return manifest


def _check_rotation(path, field, C) -> None:
    C = np.asarray(C, float)
    if not (np.allclose(C @ C.T, np.eye(3), atol=1e-9) and np.linalg.det(C) > 0):
        raise InputError(f"{path}: {field}: not a rotation matrix (C·Cᵀ ≠ I or det ≠ +1)")


# ------------------------------------------------------------------ reading a table

def read_table(path: Path, schema: str) -> dict[str, np.ndarray]:
    """One CSV table as SI arrays keyed by base column name; :class:`InputError`
    ``FILE: row N: column: reason`` for a missing, unit-less, unknown or repeated column,
    an unknown unit, a ragged row, a non-number or non-finite value."""
    columns = SCHEMAS[schema]
    by_name = {c.name: c for c in columns}
    try:
        handle = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot open ({exc.strerror or exc})") from None
    with handle:
        reader = csv.reader(handle)
        try:
            header = next(reader)
            rows = [(reader.line_num, r) for r in reader if r and any(x.strip() for x in r)]
        except StopIteration:
            raise InputError(f"{path}: row 1: empty file (expected a header row)") from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: row {reader.line_num}: not CSV text ({exc.__class__.__name__})") from None
    header = [h.strip() for h in header]
    layout = {}                                          # base name → (index, factor, header text)
    for i, h in enumerate(header):
        col = by_name.get(h)
        if col is not None and col.dimension is not None:
            raise InputError(f"{path}: row 1: {h}: no unit in the column name "
                             f"(write {_expected(col)})")
        if col is None:
            base, _, unit = h.partition("_")
            col = by_name.get(base)
            if col is None or col.dimension is None:
                raise InputError(f"{path}: row 1: {h}: unknown column (a {schema} table has "
                                 f"{', '.join(_expected(c) for c in columns)})")
            factors = UNITS[col.dimension]
            if unit not in factors:
                raise InputError(f"{path}: row 1: {h}: unknown unit {unit!r} for {col.name} "
                                 f"(known: {', '.join(factors)})")
            factor = factors[unit]
        else:
            factor = None
        if col.name in layout:
            raise InputError(f"{path}: row 1: {h}: column {col.name} given twice")
        layout[col.name] = (i, factor, h)
    for col in columns:
        if col.required and col.name not in layout:
            raise InputError(f"{path}: row 1: {_expected(col)}: missing column")
    if schema == "strapdown":
        q = [c for c in ("qw", "qx", "qy", "qz") if c in layout]
        if q and len(q) != 4:
            missing = next(c for c in ("qw", "qx", "qy", "qz") if c not in layout)
            raise InputError(f"{path}: row 1: {missing}: missing column (q_platform_body needs qw, qx, qy, qz)")
    width = len(header)
    for line, r in rows:
        if len(r) != width:
            raise InputError(f"{path}: row {line}: {len(r)} fields, the header has {width}")
    out = {}
    lines = np.array([line for line, _ in rows], int)
    for name, (i, factor, h) in layout.items():
        col = by_name[name]
        texts = [r[i].strip() for _, r in rows]
        out[name] = _parse(path, lines, texts, h, col, factor)
    out["_line"] = lines
    out["_headers"] = {name: h for name, (_, _, h) in layout.items()}
    return out


def _expected(col: Column) -> str:
    if col.dimension is None:
        return col.name
    return f"{col.name}_{next(iter(UNITS[col.dimension]))}"


def _parse(path, lines, texts, header, col: Column, factor):
    if col.kind == "str":
        for line, x in zip(lines, texts):
            if not x:
                raise InputError(f"{path}: row {line}: {header}: empty")
        return np.asarray(texts, dtype=str)
    if col.kind == "bool":
        table = {"1": True, "0": False, "true": True, "false": False}
        values = []
        for line, x in zip(lines, texts):
            v = table.get(x.lower())
            if v is None:
                raise InputError(f"{path}: row {line}: {header}: {x!r} is not 0/1 or true/false")
            values.append(v)
        return np.asarray(values, bool)
    if col.kind == "int":
        values = []
        for line, x in zip(lines, texts):
            try:
                values.append(int(x))
            except ValueError:
                raise InputError(f"{path}: row {line}: {header}: {x!r} is not an integer") from None
        return np.asarray(values, np.int64)
    try:
        arr = np.asarray([float(x) for x in texts], float)
    except ValueError:
        for line, x in zip(lines, texts):
            try:
                float(x)
            except ValueError:
                raise InputError(f"{path}: row {line}: {header}: {x!r} is not a number") from None
        raise
    return arr if factor in (None, 1.0) else arr * factor


def _first(mask) -> int:
    return int(np.flatnonzero(mask)[0])


def _first_bad(bad, rows=None) -> int | None:
    """Index of the first True of ``bad`` (among ``rows`` when given), else None."""
    if rows is not None:
        bad = bad & rows
    return _first(bad) if bad.any() else None


def _check_finite(path, table, names, rows=None):
    """Every value of ``names`` finite (only on ``rows`` when given)."""
    for name in names:
        i = _first_bad(~np.isfinite(table[name]), rows)
        if i is not None:
            raise InputError(f"{path}: row {table['_line'][i]}: {_header(table, name)}: "
                             f"not a finite number ({float(table[name][i])!r})")


def _header(table, name):
    return table.get("_headers", {}).get(name, name)


def _check_time(path, table):
    t = table["t"]
    if len(t) < 2:
        raise InputError(f"{path}: {len(t)} data row(s), need at least 2")
    _check_finite(path, table, ["t"])
    bad = np.diff(t) <= 0.0
    if bad.any():
        i = _first(bad) + 1
        raise InputError(f"{path}: row {table['_line'][i]}: {_header(table, 't')}: does not increase "
                         f"({float(t[i])!r} s after {float(t[i - 1])!r} s)")


def _check_quaternion(path, table, rows=None):
    q = np.stack([table[c] for c in ("qw", "qx", "qy", "qz")], axis=1)
    i = _first_bad(np.abs(np.linalg.norm(q, axis=1) - 1.0) > QUATERNION_TOLERANCE, rows)
    if i is not None:
        raise InputError(f"{path}: row {table['_line'][i]}: qw, qx, qy, qz: not a unit quaternion "
                         f"(norm {np.linalg.norm(q[i]):.9g}, tolerance {QUATERNION_TOLERANCE:g})")
    return q


def _vec(table, names):
    return np.stack([table[n] for n in names], axis=1)


# ------------------------------------------------------------------ import

@dataclass
class Imported:
    """The records of one manifest (what ``bet import`` writes)."""

    epoch_utc: str
    dut1_s: float
    imu: list[PlatformData]
    acip: AcipData | None
    tracking: Tracking | None
    strapdown: StrapdownData | None
    initial: InitialState | None
    sources: list[Path]

    def to_h5(self, f) -> None:
        f.attrs["epoch_utc"] = self.epoch_utc
        f.attrs["dut1_s"] = self.dut1_s
        for rec in (*self.imu, self.acip, self.tracking, self.strapdown, self.initial):
            if rec is not None:
                rec.to_h5(f)


def import_tables(manifest_path) -> Imported:
    """Read a manifest and its tables (module docstring); nothing is written."""
    manifest_path = Path(manifest_path)
    m = read_manifest(manifest_path)
    folder = manifest_path.parent
    sources = []

    def table(field, rel, schema):
        path = folder / rel
        sources.append(path)
        if not path.is_file():
            raise InputError(f"{manifest_path}: {field}: {path} is not a file")
        return path, read_table(path, schema)

    imu = []
    for k, spec in enumerate(m.imu):
        path, tb = table(f"imu.{k}.table", spec.table, "imu")
        _check_time(path, tb)
        valid = tb["valid"] if "valid" in tb else np.ones(len(tb["t"]), bool)
        _check_finite(path, tb, ["qw", "qx", "qy", "qz", "vx", "vy", "vz"], rows=valid)
        q = _check_quaternion(path, tb, rows=valid)
        try:
            imu.append(PlatformData(unit=spec.unit, t=tb["t"], v_m50=_vec(tb, ("vx", "vy", "vz")),
                                    q_body_platform=q, valid=valid, C_platform_m50=np.asarray(spec.refsmmat, float),
                                    lever_arm_m=np.asarray(spec.lever_arm_m, float),
                                    velocity_latency_s=spec.velocity_latency_s))
        except InputError as exc:
            raise InputError(f"{manifest_path}: imu.{k}: {exc}") from None
    acip = None
    if m.acip is not None:
        path, tb = table("acip.table", m.acip.table, "acip")
        _check_time(path, tb)
        _check_finite(path, tb, ["wx", "wy", "wz", "fx", "fy", "fz"])
        acip = AcipData(t=tb["t"], w_body=_vec(tb, ("wx", "wy", "wz")), f_body=_vec(tb, ("fx", "fy", "fz")),
                        lever_arm_m=np.asarray(m.acip.lever_arm_m, float))
    tracking = None
    if m.tracking is not None:
        spath, st = table("tracking.stations", m.tracking.stations, "stations")
        if len(st["name"]) == 0:
            raise InputError(f"{spath}: no station rows")
        _check_finite(spath, st, ["lat", "lon", "alt"])
        path, tb = table("tracking.table", m.tracking.table, "tracking")
        if len(tb["t"]) == 0:
            raise InputError(f"{path}: no tracking rows")
        _check_finite(path, tb, ["t", "value", "sigma"])
        n_st = len(st["name"])
        bad = (tb["station"] < 0) | (tb["station"] >= n_st)
        if bad.any():
            i = _first(bad)
            raise InputError(f"{path}: row {tb['_line'][i]}: station: {tb['station'][i]} is not a station "
                             f"({spath.name} lists {n_st}: 0…{n_st - 1})")
        bad = ~np.isin(tb["kind"], list(MEASUREMENT_UNITS))
        if bad.any():
            i = _first(bad)
            raise InputError(f"{path}: row {tb['_line'][i]}: kind: {str(tb['kind'][i])!r} is not one of "
                             f"{', '.join(MEASUREMENT_UNITS)}")
        bad = tb["sigma"] <= 0.0
        if bad.any():
            raise InputError(f"{path}: row {tb['_line'][_first(bad)]}: {_header(tb, 'sigma')}: not positive")
        bad = np.diff(tb["t"]) < 0.0
        if bad.any():
            i = _first(bad) + 1
            raise InputError(f"{path}: row {tb['_line'][i]}: {_header(tb, 't')}: goes back ({float(tb['t'][i])!r} s after "
                             f"{float(tb['t'][i - 1])!r} s; rows of one time may repeat, never decrease)")
        tracking = Tracking(t=tb["t"], station=tb["station"], kind=tb["kind"], value=tb["value"],
                            sigma=tb["sigma"], stations=Stations(name=st["name"], lat=st["lat"],
                                                                 lon=st["lon"], alt=st["alt"]))
    strapdown = None
    if m.strapdown is not None:
        path, tb = table("strapdown.table", m.strapdown.table, "strapdown")
        _check_time(path, tb)
        _check_finite(path, tb, ["wx", "wy", "wz", "fx", "fy", "fz"])
        q = None
        if "qw" in tb:
            _check_finite(path, tb, ["qw", "qx", "qy", "qz"])
            q = _check_quaternion(path, tb)
        if "attitude_noise_gain" in tb:
            _check_finite(path, tb, ["attitude_noise_gain"])
        C = None if m.strapdown.refsmmat is None else np.asarray(m.strapdown.refsmmat, float)
        strapdown = StrapdownData(t=tb["t"], w_body=_vec(tb, ("wx", "wy", "wz")),
                                  f_body=_vec(tb, ("fx", "fy", "fz")), in_gap=tb["in_gap"],
                                  unit=tb["unit"], q_platform_body=q, C_platform_m50=C,
                                  attitude_noise_gain=tb.get("attitude_noise_gain"))
    initial = None
    if m.initial_state is not None:
        s = m.initial_state
        initial = InitialState(t=s.t, r_m50=np.asarray(s.r_m50, float), v_m50=np.asarray(s.v_m50, float))
    return Imported(m.epoch_utc, m.dut1_s, imu, acip, tracking, strapdown, initial, sources)


# ------------------------------------------------------------------ export

def _write_csv(path: Path, header: list[str], columns: list[np.ndarray]) -> None:
    """One CSV; floats as repr (exact round trip), booleans 0/1."""
    texts = []
    for c in columns:
        c = np.asarray(c)
        if c.dtype == bool:
            texts.append(np.where(c, "1", "0").tolist())
        elif c.dtype.kind in "iu":
            texts.append([str(int(x)) for x in c.tolist()])
        elif c.dtype.kind in "US":
            texts.append([str(x) for x in c.tolist()])
        else:
            texts.append([repr(float(x)) for x in c.tolist()])
    with path.open("w", newline="", encoding="utf-8") as handle:
        w = csv.writer(handle, lineterminator="\n")
        w.writerow(header)
        w.writerows(zip(*texts))


EXPORTED = {"imu", "acip", "tracking", "strapdown", "initial_state"}


def export_tables(h5_path, outdir) -> Path:
    """Every record of ``h5_path`` that :mod:`estimator.records` defines → ``outdir``:
    ``manifest.yaml`` and one CSV per record, in SI with the units in the column names.
    Other groups (``/truth``, ``/estimate``, ``/preprocess``, ``/sensor_errors``, …) are
    listed under ``not_exported``. Written to a temporary sibling folder, then moved in."""
    import yaml

    from estimator.h5store import open_h5
    outdir = Path(outdir)
    manifest: dict = {"format": FORMAT}
    with open_h5(h5_path) as f:
        if "epoch_utc" not in f.attrs:
            raise InputError(f"{h5_path}: missing root attribute epoch_utc (the time origin)")
        manifest["epoch_utc"] = str(f.attrs["epoch_utc"])
        manifest["dut1_s"] = float(f.attrs.get("dut1_s", 0.0))
        imu = [PlatformData.from_h5(f, u) for u in PlatformData.units_in(f)]
        acip = AcipData.from_h5(f) if "acip" in f else None
        tracking = Tracking.from_h5(f) if "tracking" in f else None
        strapdown = StrapdownData.from_h5(f) if "strapdown" in f else None
        initial = InitialState.from_h5(f) if "initial_state" in f else None
        skipped = sorted(k for k in f.keys() if k not in EXPORTED)
    if not (imu or acip or tracking or strapdown):
        raise InputError(f"{h5_path}: nothing to export (no /imu/N, /acip, /tracking or /strapdown)")
    outdir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=outdir.parent))
    try:
        files = []
        if imu:
            manifest["imu"] = []
        for rec in imu:
            name = f"imu_{rec.unit}.csv"
            _write_csv(tmp / name, ["t_s", "qw", "qx", "qy", "qz", "vx_mps", "vy_mps", "vz_mps", "valid"],
                       [rec.t, *rec.q_body_platform.T, *rec.v_m50.T, rec.valid])
            manifest["imu"].append({"unit": rec.unit, "table": name, "refsmmat": rec.C_platform_m50.tolist(),
                                    "lever_arm_m": rec.lever_arm_m.tolist(),
                                    "velocity_latency_s": float(rec.velocity_latency_s)})
            files.append(name)
        if acip is not None:
            _write_csv(tmp / "acip.csv", ["t_s", "wx_radps", "wy_radps", "wz_radps", "fx_mps2", "fy_mps2", "fz_mps2"],
                       [acip.t, *acip.w_body.T, *acip.f_body.T])
            manifest["acip"] = {"table": "acip.csv", "lever_arm_m": acip.lever_arm_m.tolist()}
            files.append("acip.csv")
        if tracking is not None:
            s = tracking.stations
            _write_csv(tmp / "stations.csv", ["name", "lat_rad", "lon_rad", "alt_m"],
                       [np.asarray(s.name, str), s.lat, s.lon, s.alt])
            _write_csv(tmp / "tracking.csv", ["t_s", "station", "kind", "value_si", "sigma_si"],
                       [tracking.t, np.asarray(tracking.station, np.int64), np.asarray(tracking.kind, str),
                        tracking.value, tracking.sigma])
            manifest["tracking"] = {"table": "tracking.csv", "stations": "stations.csv"}
            files += ["stations.csv", "tracking.csv"]
        if strapdown is not None:
            header = ["t_s", "wx_radps", "wy_radps", "wz_radps", "fx_mps2", "fy_mps2", "fz_mps2", "in_gap", "unit"]
            cols = [strapdown.t, *strapdown.w_body.T, *strapdown.f_body.T, strapdown.in_gap,
                    np.asarray(strapdown.unit, np.int64)]
            if strapdown.q_platform_body is not None:
                header += ["qw", "qx", "qy", "qz"]
                cols += list(strapdown.q_platform_body.T)
            if strapdown.attitude_noise_gain is not None:
                header.append("attitude_noise_gain")
                cols.append(strapdown.attitude_noise_gain)
            _write_csv(tmp / "strapdown.csv", header, cols)
            manifest["strapdown"] = {"table": "strapdown.csv"}
            if strapdown.C_platform_m50 is not None:
                manifest["strapdown"]["refsmmat"] = np.asarray(strapdown.C_platform_m50, float).tolist()
            files.append("strapdown.csv")
        if initial is not None:
            manifest["initial_state"] = {"t": initial.t, "r_m50": initial.r_m50.tolist(),
                                         "v_m50": initial.v_m50.tolist()}
        if skipped:
            manifest["not_exported"] = skipped
        head = ("# bet export of {src}: text tables in SI, units in the column names.\n"
                "# Read back with: bet import manifest.yaml -o FILE.h5\n").format(src=h5_path)
        (tmp / "manifest.yaml").write_text(head + yaml.safe_dump(manifest, sort_keys=False, default_flow_style=None, width=200), encoding="utf-8")
        files.append("manifest.yaml")
        outdir.mkdir(parents=True, exist_ok=True)
        for name in files:
            os.replace(tmp / name, outdir / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return outdir / "manifest.yaml"
