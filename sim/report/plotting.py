"""What every figure of the report shares: matplotlib on the Agg backend, unit factors,
the BET / filter styles and colours, the time-axis label, and :func:`save_figure`
(written through a temporary sibling renamed into place)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


G0 = 9.80665
DPS = 180.0 / np.pi
ARCSEC = 180.0 / np.pi * 3600.0
ERROR_ROWS = (("pos", "Position error", "m", 1.0), ("vel", "Velocity error", "m/s", 1.0),
              ("att", "Attitude error", "arcsec", ARCSEC))
"""State group → (panel label, plotted unit, SI → unit factor)."""
BET_STYLE = dict(color="tab:blue", lw=1.0)
FILTER_STYLE = dict(color="tab:orange", lw=0.8)
PAIR_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
FORMULATION_COLOURS = {"hybrid": "tab:blue", "classical": "tab:orange",
                       "classical_no_misalignment": "tab:red"}


def time_label(epoch_utc: str | None) -> str:
    return f"Time, s past epoch ({epoch_utc} UTC)" if epoch_utc else "Time, s past epoch"


def positive(y: np.ndarray) -> np.ndarray:
    """``y`` with non-positive and non-finite values masked (NaN) for a log axis."""
    y = np.asarray(y, float)
    return np.where(np.isfinite(y) & (y > 0), y, np.nan)


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Save ``fig`` as PNG at ``path`` through a temporary sibling renamed into place on
    success (creating the folder), and close it; nothing half-written is left behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path
