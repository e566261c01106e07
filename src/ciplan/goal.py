"""The user's command: where the base must be at the end of the horizon."""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ciplan.errors import InputError, validation_message


class Goal(BaseModel):
    """Base x-y position (m) and optionally yaw (rad) at the end of the horizon (s).

    The terminal constraint is a box: |x − x_goal|, |y − y_goal| ≤ position_tolerance, and
    |yaw − yaw_goal| ≤ yaw_tolerance when yaw is commanded (yaw = None leaves it free).
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
    x: float = Field(description="m, world frame")
    y: float = Field(0.0, description="m, world frame")
    yaw: float | None = Field(None, description="rad, or None when not commanded")
    horizon: float = Field(2.0, gt=0, le=30, description="s")
    position_tolerance: float = Field(0.05, gt=0, description="m")
    yaw_tolerance: float = Field(0.05, gt=0, description="rad")

    @property
    def yaw_commanded(self) -> bool:
        return self.yaw is not None

    @property
    def distance(self) -> float:
        return math.hypot(self.x, self.y)


def make_goal(x: float = 1.0, y: float = 0.0, yaw: float | None = 0.0, horizon: float = 2.0,
              **tolerances) -> Goal:
    """A validated Goal; bad values raise InputError naming the field and the value.

    Validation is strict: numbers must be real numbers (an int is fine, a string or a
    boolean is not), finite, and the horizon and tolerances positive.
    """
    values = dict(x=x, y=y, yaw=yaw, horizon=horizon, **tolerances)
    values = {key: float(value) if isinstance(value, np.floating | np.integer) else value
              for key, value in values.items()}
    try:
        return Goal.model_validate(values, strict=True)
    except ValidationError as error:
        raise InputError(validation_message(error, "goal")) from None
