"""The ``sweep`` section of a scenario: its schema, imported by both the scenario
(sim.scenario) and the sweep engine (sim.sweep), so neither imports the other at module
level."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from estimator.filter import FORMULATIONS
from sim.schema import StrictModel


class SweepSettings(StrictModel):
    """The ``sweep`` section: the swept field (dotted key), its values, runs per point."""

    param: str = Field(min_length=1)
    values: list[Any] = Field(min_length=1)
    runs: int = Field(1, ge=1)
    formulations: list[Literal["hybrid", "classical", "classical_no_misalignment"]] = list(FORMULATIONS)
