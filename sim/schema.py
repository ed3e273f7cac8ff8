"""Base for every scenario section: unknown keys are errors, values are validated, and no
number field accepts NaN or ±inf."""

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field


class StrictModel(BaseModel):
    """A scenario section. Field names carry their unit (``_deg``, ``_m``, ``_ug``…)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


_BodyCoordinate = Annotated[float, Field(ge=-50.0, le=50.0)]
LeverArm = tuple[_BodyCoordinate, _BodyCoordinate, _BodyCoordinate]
"""A sensor's mounting position in body axes from the CG, m (inside the vehicle: each
component within ±50 m)."""
