"""Provenance: whether two results files come from the same flight.

``bet score FILE --truth TRUTH`` scores FILE's data against TRUTH's ``/truth``; when both
files carry the resolved scenario (root attribute ``scenario_yaml``) their ``truth``
sections must agree (the same entry, vehicle, guidance and end), else the score would
measure the distance between two flights (an entry of another scenario at the same epoch
scores at hundreds of km).
"""

from __future__ import annotations

import yaml

from estimator.errors import InputError


def _truth_section(attrs) -> dict | None:
    text = attrs.get("scenario_yaml")
    if text is None:
        return None
    text = text.decode() if isinstance(text, bytes) else str(text)
    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, ValueError):
        return None
    return data.get("truth") if isinstance(data, dict) else None


def first_difference(a, b, prefix: str = "") -> str | None:
    """The dotted key of the first leaf where ``a`` and ``b`` differ, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            found = first_difference(a.get(key), b.get(key), f"{prefix}.{key}" if prefix else str(key))
            if found:
                return found
        return None
    return None if a == b else (prefix or "(root)")


def check_same_flight(path, attrs, truth_path, truth_attrs) -> None:
    """Refuse scoring ``path`` against the truth of another scenario's flight."""
    mine, theirs = _truth_section(attrs), _truth_section(truth_attrs)
    if mine is None or theirs is None:
        return
    key = first_difference(mine, theirs, "truth")
    if key is not None:
        raise InputError(f"{path}: was made from another flight than {truth_path}'s /truth ({key} "
                         f"differs); score it against the truth file of its own scenario")
