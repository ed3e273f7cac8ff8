"""The vehicle's aerodynamic database, read from its JSBSim vehicle file: C_L, C_D and C_Y
as the functions ``aero/coefficient/CL``, ``…/CD``, ``…/CY`` of the ``<aerodynamics>``
section, evaluated with JSBSim's semantics, and the mass and reference area.

``<table>``: JSBSim ``FGTable::GetValue`` — linear interpolation between the bracketing
breakpoints, the interpolation factor clamped to [0, 1] (constant beyond the ends), in
two dimensions first along the rows, then along the columns. ``<product>``, ``<sum>``,
``<value>`` and ``<property>`` as in ``FGFunction``. The properties a coefficient may read
are the air data: ``aero/alpha-rad``, ``aero/alpha-deg``, ``aero/beta-rad``,
``aero/beta-deg``, ``velocities/mach``; anything else is refused (one line).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimator.errors import InputError

COEFFICIENTS = ("CL", "CD", "CY")
REQUIRED = ("CL", "CD")
RAD_DEG = 57.295779513082320876798154814105
"""JSBSim's radtodeg (FGJSBBase)."""
LB_KG = 0.45359237
FT_M = 0.3048
AIR_DATA_PROPERTIES = ("aero/alpha-rad", "aero/alpha-deg", "aero/beta-rad", "aero/beta-deg", "velocities/mach")


def table_lookup(breakpoints: np.ndarray, values: np.ndarray, key) -> np.ndarray:
    """1-D JSBSim table: linear between breakpoints, clamped beyond the ends."""
    key = np.asarray(key, float)
    i = np.clip(np.searchsorted(breakpoints, key, side="left"), 1, len(breakpoints) - 1)
    lo, hi = breakpoints[i - 1], breakpoints[i]
    f = np.clip((key - lo) / (hi - lo), 0.0, 1.0)
    return f * values[i] + (1.0 - f) * values[i - 1]


def table_lookup_2d(rows: np.ndarray, cols: np.ndarray, data: np.ndarray, row_key, col_key) -> np.ndarray:
    """2-D JSBSim table (FGTable::GetValue(row, column)): factors clamped to [0, 1]."""
    rk, ck = np.broadcast_arrays(np.asarray(row_key, float), np.asarray(col_key, float))
    c = np.clip(np.searchsorted(cols, ck, side="left"), 1, len(cols) - 1)
    cf = np.clip((ck - cols[c - 1]) / (cols[c] - cols[c - 1]), 0.0, 1.0)
    r = np.clip(np.searchsorted(rows, rk, side="left"), 1, len(rows) - 1)
    rf = np.clip((rk - rows[r - 1]) / (rows[r] - rows[r - 1]), 0.0, 1.0)
    col1 = rf * data[r, c - 1] + (1.0 - rf) * data[r - 1, c - 1]
    col2 = rf * data[r, c] + (1.0 - rf) * data[r - 1, c]
    return col1 + cf * (col2 - col1)


class _Node:
    """One element of a JSBSim function, evaluated over arrays of air data."""

    def __init__(self, el: ET.Element, where: str):
        self.tag = el.tag
        self.where = where
        if el.tag == "value":
            self.value = float(el.text)
        elif el.tag == "property":
            self.name = el.text.strip()
            if self.name not in AIR_DATA_PROPERTIES:
                raise InputError(f"{where}: property {self.name} is not air data "
                                 f"({', '.join(AIR_DATA_PROPERTIES)})")
        elif el.tag in ("product", "sum"):
            self.children = [_Node(c, where) for c in el if c.tag != "description"]
        elif el.tag == "table":
            self._table(el)
        else:
            raise InputError(f"{where}: <{el.tag}> is not supported (table, product, sum, value, property)")

    def _table(self, el):
        ivars = el.findall("independentVar")
        text = el.findtext("tableData")
        if not ivars or text is None:
            raise InputError(f"{self.where}: <table> without independentVar or tableData")
        self.keys = {iv.get("lookup", "row"): iv.text.strip() for iv in ivars}
        for name in self.keys.values():
            if name not in AIR_DATA_PROPERTIES:
                raise InputError(f"{self.where}: table variable {name} is not air data")
        try:
            lines = [[float(x) for x in line.split()] for line in text.strip().splitlines() if line.strip()]
        except ValueError:
            raise InputError(f"{self.where}: tableData is not numeric") from None
        if len(ivars) == 1:
            arr = np.array(lines)
            if arr.ndim != 2 or arr.shape[1] != 2:
                raise InputError(f"{self.where}: a 1-D table has two columns")
            self.rows, self.data = arr[:, 0], arr[:, 1]
            self.cols = None
        else:
            self.cols = np.array(lines[0])
            body = np.array(lines[1:])
            if body.ndim != 2 or body.shape[1] != len(self.cols) + 1:
                raise InputError(f"{self.where}: tableData rows do not match its {len(self.cols)} columns")
            self.rows, self.data = body[:, 0], body[:, 1:]
        for name, bp in (("row", self.rows), ("column", self.cols)):
            if bp is not None and (len(bp) < 2 or np.any(np.diff(bp) <= 0)):
                raise InputError(f"{self.where}: table {name} breakpoints must increase (at least two)")

    def __call__(self, air: dict) -> np.ndarray:
        if self.tag == "value":
            return np.asarray(self.value)
        if self.tag == "property":
            return air[self.name]
        if self.tag == "product":
            out = np.asarray(1.0)
            for c in self.children:
                out = out * c(air)
            return out
        if self.tag == "sum":
            out = np.asarray(0.0)
            for c in self.children:
                out = out + c(air)
            return out
        if self.cols is None:
            return table_lookup(self.rows, self.data, air[self.keys["row"]])
        return table_lookup_2d(self.rows, self.cols, self.data, air[self.keys["row"]], air[self.keys["column"]])


@dataclass
class AeroDatabase:
    """C_L, C_D (and C_Y, 0 when the file has none) of a vehicle, its mass and reference area."""

    path: str
    mass_kg: float
    area_m2: float
    functions: dict

    @classmethod
    def from_xml(cls, path: str | Path) -> "AeroDatabase":
        """Read a JSBSim vehicle file; :class:`InputError` (one line) when it cannot be read or
        lacks the coefficient functions, the mass or the wing area."""
        path = Path(path)
        try:
            root = ET.parse(path).getroot()
        except FileNotFoundError:
            raise InputError(f"{path}: no such vehicle file") from None
        except (ET.ParseError, OSError) as exc:
            raise InputError(f"{path}: not a readable vehicle XML file ({exc})") from None
        aero = root.find("aerodynamics")
        found = {}
        for el in (aero.iter("function") if aero is not None else ()):
            name = el.get("name", "")
            if name.startswith("aero/coefficient/") and name.split("/")[-1] in COEFFICIENTS:
                body = [c for c in el if c.tag != "description"]
                if len(body) != 1:
                    raise InputError(f"{path}: function {name}: expected one element")
                found[name.split("/")[-1]] = _Node(body[0], f"{path}: function {name}")
        missing = [c for c in REQUIRED if c not in found]
        if missing:
            raise InputError(f"{path}: aerodynamics: no function aero/coefficient/{missing[0]} "
                             f"(the database needs the {' and '.join(REQUIRED)} tables)")
        return cls(str(path), _quantity(root, "mass_balance/emptywt", path, {"KG": 1.0, "LBS": LB_KG}),
                   _quantity(root, "metrics/wingarea", path, {"M2": 1.0, "FT2": FT_M ** 2}), found)

    def coefficients(self, alpha_rad, beta_rad, mach) -> dict[str, np.ndarray]:
        """{"CL", "CD", "CY"} at the given air data (arrays broadcast together)."""
        alpha, beta, mach = np.broadcast_arrays(*(np.asarray(x, float) for x in (alpha_rad, beta_rad, mach)))
        air = {"aero/alpha-rad": alpha, "aero/alpha-deg": alpha * RAD_DEG, "aero/beta-rad": beta,
               "aero/beta-deg": beta * RAD_DEG, "velocities/mach": mach}
        return {c: np.broadcast_to(self.functions[c](air), alpha.shape).astype(float) if c in self.functions
                else np.zeros(alpha.shape) for c in COEFFICIENTS}


def _quantity(root, where: str, path, units: dict) -> float:
    el = root.find(where)
    if el is None or el.text is None:
        raise InputError(f"{path}: no <{where}> (the aerodynamics need the mass and the reference area)")
    unit = el.get("unit", next(iter(units))).upper()
    try:
        value = float(el.text) * units[unit]
    except (KeyError, ValueError):
        raise InputError(f"{path}: <{where}> {el.text.strip()} {unit}: not a number in {', '.join(units)}") from None
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{path}: <{where}> must be positive")
    return value
