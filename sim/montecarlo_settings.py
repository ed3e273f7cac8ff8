"""The ``montecarlo`` section of a scenario: its schema, imported by both the scenario
(sim.scenario) and the Monte Carlo engine (sim.montecarlo), so neither imports the other
at module level."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from sim.schema import StrictModel


class MonteCarloSettings(StrictModel):
    """The ``montecarlo`` section of a scenario: what is dispersed besides the sensors
    (which always are), with the 1σ of each dispersion."""

    disperse: list[Literal["entry_state", "atmosphere"]] = []
    entry_altitude_m: float = Field(500.0, ge=0.0)
    entry_speed_mps: float = Field(5.0, ge=0.0)
    entry_flight_path_deg: float = Field(0.02, ge=0.0)
    entry_heading_deg: float = Field(0.05, ge=0.0)
    entry_latitude_deg: float = Field(0.02, ge=0.0)
    entry_longitude_deg: float = Field(0.02, ge=0.0)
    atmosphere_delta_t_k: float = Field(5.0, ge=0.0, description="1σ of truth.atmosphere.delta_t_k")
    atmosphere_graded_delta_t_k: float = Field(5.0, ge=0.0, description="1σ of truth.atmosphere.graded_delta_t_k")
    atmosphere_wind_mps: float = Field(10.0, ge=0.0, description="1σ per axis (north, east) of one offset "
                                       "added to every row of truth.atmosphere.wind")
