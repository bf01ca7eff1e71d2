"""The building blocks of the plan's models: the strict base model and the bounded field types.

Every section of a plan (:mod:`hoexp.plan.schema`, :mod:`hoexp.plan.analysis_settings`) is a
frozen model that refuses unknown fields; numbers are finite and, where a field says so,
positive or non-negative.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from hoexp.plan.names import SAFE_NAME

__all__ = ["FiniteFloat", "NonNegFloat", "PositiveFloat", "SafeName"]

SafeName = Annotated[str, Field(pattern=SAFE_NAME.pattern)]
"""Names that become folder names (plan, subject, condition): no separators, no dots first."""
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
