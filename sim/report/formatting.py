"""Values for the report page: escaped text, numbers to a few significant figures, table
cells carrying the exact value in ``data-value``."""

from __future__ import annotations

import numpy as np


def attr_text(v):
    return v.decode() if isinstance(v, bytes) else (None if v is None else str(v))


def esc(v) -> str:
    import html
    return html.escape("" if v is None else str(v), quote=True)


def fmt(v, digits: int = 4) -> str:
    """A number for the page: ``digits`` significant figures (``n/a`` for None / NaN)."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    try:
        x = float(v)
    except (TypeError, ValueError):
        return esc(v)
    if not np.isfinite(x):
        return "n/a"
    return f"{x:.{digits}g}"


def cell(key: str, v) -> str:
    """A table cell with the exact value in ``data-value`` (for machines) and
    :func:`fmt` as its text (for people)."""
    exact = "" if v is None else (repr(float(v)) if isinstance(v, float) else str(v))
    return f'<td class="num" data-key="{esc(key)}" data-value="{esc(exact)}">{fmt(v)}</td>'


def get_dotted(d, dotted: str):
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d
