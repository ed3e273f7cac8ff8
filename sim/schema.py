"""Base for every scenario section: unknown keys are errors, values are validated, and no
number field accepts NaN or ±inf."""

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A scenario section. Field names carry their unit (``_deg``, ``_m``, ``_ug``…)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
