"""The BET of any formulation (DESIGN.md, "Estimator formulations"): ``hybrid`` by
:func:`estimator.filter.estimate`, ``classical`` and ``classical_no_misalignment`` by
:func:`estimator.classical.estimate` — two code paths on the shared machinery of
:mod:`estimator.filter` and :mod:`estimator.iteration`."""

from __future__ import annotations

from estimator import classical, filter
from estimator.estimate import Estimate


def estimate(strapdown, tracking, initial, frames, options: filter.EstimatorOptions | None = None,
             acip=None) -> Estimate:
    """The BET of ``options.formulation`` from equivalent strapdown data and tracking; with
    ``dynamic_data: acip`` from the ``acip`` record (:mod:`estimator.acip_bet`)."""
    options = (options or filter.EstimatorOptions()).resolve()
    if options.dynamic_data == "acip":
        from estimator import acip_bet
        filter.check_inputs(strapdown, tracking, initial)
        return acip_bet.estimate(strapdown, acip, tracking, initial, frames, options)
    if options.formulation == "hybrid":
        return filter.estimate(strapdown, tracking, initial, frames, options)
    filter.check_inputs(strapdown, tracking, initial)
    return classical.estimate(strapdown, tracking, initial, frames, options)
