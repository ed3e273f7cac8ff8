"""Scenario files: YAML validated by pydantic, with ``--set dotted.key=value`` overrides.

Each section's schema lives beside the code that uses it (truth, each sensor,
preprocess); this module composes them and turns validation failures into one line
naming the file and the field.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from estimator.errors import InputError
from estimator.frames import parse_epoch_utc
from estimator.aero import AeroOptions
from estimator.filter import EstimatorOptions
from estimator.preprocess import PreprocessOptions
from sim.montecarlo_settings import MonteCarloSettings
from sim.schema import StrictModel
from sim.sweep_settings import SweepSettings
from sim.sensors import SensorSettings
from sim.truth import TruthSettings


MAX_OUTPUT_SAMPLES = 5_000_000
"""Upfront guard on the preprocessor's output grid: (t_end − t_start) · rate_hz + 1 above
this is refused before any work. Measured peak memory of ``bet preprocess`` with three
units is ≈ 0.5 kB per output sample (1.9 GB at 3.66 M samples: sts1 at 2000 Hz), so
≈ 2.6 GB at the limit; the default 50 Hz over a 30-min entry is 92 k samples."""


def check_output_samples(t_start_s: float, t_end_s: float, rate_hz: float, fields: str) -> int:
    """The number of output samples of a grid of ``rate_hz`` over [t_start_s, t_end_s]
    (an upper bound: the grid of estimator.preprocess.output_grid has at most this many);
    ValueError naming ``fields`` and the limit above :data:`MAX_OUTPUT_SAMPLES`."""
    n = (t_end_s - t_start_s) * rate_hz + 1.0
    if n > MAX_OUTPUT_SAMPLES:
        count = f"{n:,.0f}" if n < 1e12 else f"{n:.3g}"
        raise ValueError(f"{fields} = {count} output samples exceeds the limit of {MAX_OUTPUT_SAMPLES:,}; "
                         f"lower the rate or shorten the span")
    return max(int(n), 0)


class Scenario(StrictModel):
    """One scenario: the truth to fly, the sensors that observe it, how to process them."""

    name: str = Field(min_length=1, max_length=100, pattern=r"^[^/\x00]+$",
                      description="names the default output files: at most 100 characters, no '/'")
    description: str = ""
    seed: int = Field(0, ge=0, lt=2**63, description="master seed (fits the HDF5 root attribute, int64)")
    epoch_utc: str = Field(description="time origin t = 0, ISO-8601 UTC")
    dut1_s: float = Field(0.0, ge=-1.0, le=1.0, description="UT1 − UTC")
    truth: TruthSettings
    sensors: SensorSettings = SensorSettings()
    preprocess: PreprocessOptions = PreprocessOptions()
    estimate: EstimatorOptions = EstimatorOptions()
    aero: AeroOptions = Field(default_factory=AeroOptions,
                              description="bet run's air-data and aerodynamics stage (estimator.aero)")
    montecarlo: MonteCarloSettings = MonteCarloSettings()
    sweep: SweepSettings | None = Field(None, description="the sweep bet sweep runs without --param")
    feed_back_corrections: bool = Field(
        False, description="bet run: preprocess again with the solved gyro bias, accelerometer bias "
                           "and scale factor as eqs. 4–5 corrections; score it as strapdown_corrected")

    @field_validator("epoch_utc", mode="before")
    @classmethod
    def _epoch_from_datetime(cls, value):
        """An unquoted ISO time in YAML is a datetime (or a date): take it as that UTC time."""
        import datetime as dt
        if isinstance(value, dt.datetime):
            if value.tzinfo is not None:
                value = value.astimezone(dt.timezone.utc).replace(tzinfo=None)
            return value.isoformat()
        if isinstance(value, dt.date):
            return f"{value.isoformat()}T00:00:00"
        return value

    @field_validator("epoch_utc")
    @classmethod
    def _epoch_parses(cls, value: str) -> str:
        try:
            parse_epoch_utc(value)
        except InputError as exc:
            raise ValueError(str(exc).split(": ", 1)[-1]) from None
        return value

    @model_validator(mode="after")
    def _output_samples(self):
        """The preprocessor's output grid over the longest possible flight, before flying."""
        p, tr = self.preprocess, self.truth
        t0 = p.t_start_s if p.t_start_s is not None else tr.entry_interface.time_s
        end = tr.end.time_s if tr.end.time_s is not None else tr.end.max_time_s
        t1 = p.t_end_s if p.t_end_s is not None else end
        start = "preprocess.t_start_s" if p.t_start_s is not None else "truth.entry_interface.time_s"
        stop = ("preprocess.t_end_s" if p.t_end_s is not None else
                "truth.end.time_s" if tr.end.time_s is not None else "truth.end.max_time_s")
        check_output_samples(t0, t1, p.rate_hz, f"preprocess: ({stop} − {start}) · rate_hz + 1")
        return self

    def to_yaml(self) -> str:
        """The resolved scenario (overrides applied, defaults filled) as YAML text."""
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


def parse_override(assignment: str) -> tuple[str, list[str], object]:
    """``dotted.key=value`` → (key, its parts, the value parsed as YAML); ``stations[1]``
    is ``stations.1``. :class:`InputError` naming the key if malformed."""
    if "=" not in assignment:
        raise InputError(f"--set {assignment!r}: expected dotted.key=value")
    key, text = assignment.split("=", 1)
    key = key.strip()
    parts = re.sub(r"\[(\d+)\]", r".\1", key).split(".")
    if not all(parts):
        raise InputError(f"--set {key}: expected dotted.key=value")
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except (yaml.YAMLError, ValueError):             # ValueError: an integer of > 4300 digits
        shown = text if len(text) <= 60 else text[:40] + f"… ({len(text)} characters)"
        raise InputError(f"--set {key}: the value {shown!r} is not valid YAML (or an integer of over 4300 digits)") from None
    return key, parts, value


def apply_override(data: dict, assignment: str) -> None:
    """Apply one ``dotted.key=value`` override in place (value parsed as YAML)."""
    key, parts, value = parse_override(assignment)
    node = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise InputError(f"--set {key}: {'.'.join(parts[:i])} has {len(node)} entries; "
                                 f"{part!r} is not an index into it")
            part = int(part)
            child = node[part]
        elif isinstance(node, dict):
            child = node.get(part)
        else:
            raise InputError(f"--set {key}: {'.'.join(parts[:i])} is not a section")
        if last:
            node[part] = value
        else:
            if child is None:
                child = node[part] = {}
            if not isinstance(child, (dict, list)):
                raise InputError(f"--set {key}: {'.'.join(parts[:i + 1])} is not a section")
            node = child


def _section_model(loc: tuple):
    """The pydantic model of the section at ``loc`` (a validation error's location minus
    its last item) in :class:`Scenario`, or None (list indices and ``X | None`` followed)."""
    import typing
    from pydantic import BaseModel

    def models(annotation):
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            return [annotation]
        return [m for arg in typing.get_args(annotation) for m in models(arg)]

    model = Scenario
    for part in loc:
        if isinstance(part, int) or str(part).isdigit():
            continue                                    # into a list: same item model
        field = model.model_fields.get(str(part))
        found = models(field.annotation) if field is not None else []
        if not found:
            return None
        model = found[0]
    return model


def did_you_mean(loc: tuple) -> str:
    """`` (did you mean X?)`` for an unknown field name close to one of its section's fields
    (difflib.get_close_matches), else ``""``."""
    import difflib
    model = _section_model(tuple(loc[:-1]))
    if model is None or not isinstance(loc[-1], str):
        return ""
    close = difflib.get_close_matches(loc[-1], list(model.model_fields), n=1)
    return f" (did you mean {close[0]}?)" if close else ""


_UNION_TAG = re.compile(r"^(constrained-\w+|float|int|str|bool|none|\w+\[.*\])$")
"""The member names pydantic puts in an error's location for a union field (``one value
or one per unit``): not field names, left out of the message."""


_TYPE_MISMATCH = {"float_type", "float_parsing", "int_type", "int_parsing", "list_type", "tuple_type"}


def _field_path(err) -> tuple:
    return tuple(p for p in err["loc"] if not (isinstance(p, str) and _UNION_TAG.match(p)))


def format_validation_error(path, exc: ValidationError) -> str:
    """One line ``PATH: field.path: reason (+N more)`` for a pydantic validation error."""
    errors = exc.errors()
    field = _field_path(errors[0])
    # a union field ("one value or one per unit"): report the member the value was meant
    # for (the one whose type matched), not the first member pydantic tried
    same = [e for e in errors if _field_path(e)[:len(field)] == field]
    err = next((e for e in same if e["type"] not in _TYPE_MISMATCH), errors[0])
    loc = ".".join(str(p) for p in _field_path(err))
    msg = err["msg"].removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        msg = "unknown field" + (did_you_mean(tuple(err["loc"])) if err["loc"] else "")
    more = f" (+{exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
    if not loc:                  # a Scenario-wide check: its message names the fields
        return f"{path}: {msg}{more}"
    return f"{path}: {loc}: {msg}{more}"


def _read_mapping(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such scenario file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a scenario file") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a UTF-8 text file (byte {exc.start}); a scenario is YAML text") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc.__class__.__name__})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark else ""
        raise InputError(f"{path}:{where}: not valid YAML") from None
    except ValueError as exc:                        # an integer of more than 4300 digits
        raise InputError(f"{path}: a value is out of range ({' '.join(str(exc).split()[:6])}…)") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: a scenario is a mapping of fields")
    return data


def _merge(base: dict, top: dict) -> dict:
    """``top`` over ``base``: mappings merge key by key, anything else replaces."""
    out = dict(base)
    for key, value in top.items():
        out[key] = _merge(base[key], value) if isinstance(value, dict) and isinstance(base.get(key), dict) else value
    return out


def read_scenario_data(path: Path, _seen: tuple = ()) -> dict:
    """The mapping of a scenario file, with ``extends: other.yaml`` (relative to the file)
    resolved: the other file's fields, overridden key by key by this file's."""
    data = _read_mapping(path)
    parent = data.pop("extends", None)
    if parent is None:
        return data
    base_path = (path.parent / str(parent)).resolve()
    if base_path in _seen:
        raise InputError(f"{path}: extends: {parent} makes a cycle")
    base = read_scenario_data(base_path, (*_seen, path.resolve()))
    base.pop("name", None)
    base.pop("description", None)
    return _merge(base, data)


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read, override and validate a scenario file; raise :class:`InputError` in one line."""
    path = Path(path)
    data = read_scenario_data(path)
    for assignment in overrides:
        apply_override(data, assignment)
    data.setdefault("name", path.stem)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(path, exc)) from None


def _flatten(node, prefix: str = "") -> dict:
    """``{dotted.key: leaf}`` of a scenario dump (mappings descended, lists of mappings by index)."""
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list) and node and all(isinstance(v, dict) for v in node):
        items = ((str(i), v) for i, v in enumerate(node))
    else:
        return {prefix.rstrip("."): node}
    out = {}
    for key, value in items:
        out.update(_flatten(value, f"{prefix}{key}."))
    return out


IDENTITY_FIELDS = ("name", "description")
"""Fields that do not count as a change of the scenario for :func:`override_digest`."""


def override_diff(path: str | Path, overrides, scenario: Scenario | None = None) -> dict:
    """The fields the ``--set`` overrides change in the resolved scenario of ``path``:
    ``{dotted.key: new value}`` (JSON values; ``None`` for a field the overrides remove),
    without ``name``/``description``. When the file alone does not validate, the normalized
    override list itself (``{key: parsed value}``, the last assignment of a key winning)."""
    scenario = scenario if scenario is not None else load_scenario(path, overrides)
    new = _flatten(scenario.model_dump(mode="json"))
    try:
        base = _flatten(load_scenario(path).model_dump(mode="json"))
    except InputError:                          # only the overrides make it valid
        out = {}
        for assignment in overrides:
            _, parts, value = parse_override(assignment)
            out[".".join(parts)] = value
        return out
    return {k: new.get(k) for k in sorted(set(base) | set(new))
            if k.split(".")[0] not in IDENTITY_FIELDS and base.get(k, ...) != new.get(k, ...)}


def override_digest(path: str | Path, overrides, scenario: Scenario | None = None) -> str | None:
    """8 hex digits naming what ``--set`` changed: sha256 of :func:`override_diff` as
    canonical JSON (sorted keys, no spaces). None when the overrides change nothing. The
    same resolved scenario gives the same digest whatever the order or spelling of the
    overrides (``stations[1]`` = ``stations.1``, ``1`` = ``1.0`` for a float field)."""
    if not overrides:
        return None
    diff = override_diff(path, overrides, scenario)
    if not diff:
        return None
    text = json.dumps(diff, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:8]


def output_stem(path: str | Path, overrides, scenario: Scenario) -> str:
    """The stem of a default output name: ``<scenario>``, or ``<scenario>-<digest>`` when
    ``--set`` changed the scenario (so a study never overwrites the baseline's results)."""
    digest = override_digest(path, overrides, scenario)
    return scenario.name if digest is None else f"{scenario.name}-{digest}"
