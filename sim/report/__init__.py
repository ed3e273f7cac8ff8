"""The report: figures of a results file and an ``index.html`` page. One module per kind
of figure, one for the page:

- :mod:`sim.report.paper`       the paper's Figs. 3–8 (fig3.png … fig8.png), truth overlaid
- :mod:`sim.report.estimate`    single run: BET errors and tracking residuals per formulation
- :mod:`sim.report.redundancy`  single run: the tri-redundant IMU comparison
- :mod:`sim.report.montecarlo`  Monte Carlo envelopes and NEES
- :mod:`sim.report.sweep`       the sweep's BET rms against the swept value
- :mod:`sim.report.figures`     ``make_figures``: the figures of a file, by its kind
- :mod:`sim.report.tables`      the page's key-number tables
- :mod:`sim.report.page`        ``make_report``: the page (style and image check: page.css,
  image_check.js, package data)
- :mod:`sim.report.plotting`, :mod:`sim.report.formatting`  what the figures and the page share

Every PNG is written to a temporary sibling and renamed into place when complete. The
public names of the modules are importable from ``sim.report`` as before the split.
"""

from sim.report.plotting import (  # noqa: F401
    ARCSEC, BET_STYLE, DPS, ERROR_ROWS, FILTER_STYLE, FORMULATION_COLOURS, G0, PAIR_COLOURS,
    positive, save_figure, time_label)
from sim.report.formatting import (  # noqa: F401
    attr_text, cell, esc, fmt, get_dotted)
from sim.report.paper import (  # noqa: F401
    ACCEL_LABELS, GAP_WINDOW_S, PAPER_GAP_S, QUIESCENT_S, RATE_LABELS, REVERSAL_WINDOW_S,
    FigurePlan, Series, figure_channels, figure_plan, file_gap, mu_sigma_text, paper_figures)
from sim.report.estimate import (  # noqa: F401
    RESIDUAL_KINDS, TRACKED_STYLE, bet_errors_figure, estimate_figures, residuals_figure)
from sim.report.montecarlo import (  # noqa: F401
    GROUP_SLICES, MC_FORMAT, MC_RUN_LINES, RUN_STYLE, MonteCarloResults, is_montecarlo,
    mc_envelopes_figure, mc_nees_figure, montecarlo_figures, read_montecarlo)
from sim.report.sweep import (  # noqa: F401
    SWEEP_FORMAT, UNIT_SUFFIXES, sweep_axis, sweep_figure)
from sim.report.redundancy import (  # noqa: F401
    redundancy_data, redundancy_figure)
from sim.report.figures import (  # noqa: F401
    make_figures)
from sim.report.tables import (  # noqa: F401
    MC_KEYS, RUN_ROWS, SWEEP_COLUMNS, mc_tables, run_tables, sweep_table)
from sim.report.page import (  # noqa: F401
    CAPTIONS, REPO_ROOT, make_report, page_asset, scenario_command)
