"""The plan's ``analysis`` section: the ARX order grid, the resampling rate and the penalties c.

:class:`Analysis` is what :mod:`hoexp.plan.schema`'s :class:`~hoexp.plan.schema.Plan` holds
(re-exported there); the identification itself is :mod:`hoexp.analysis`.
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, model_validator

from hoexp.plan.fields import PositiveFloat, _Strict

__all__ = ["MAX_GRID_MODELS", "MAX_ORDER", "Analysis", "AnalysisGrid", "Range"]

MAX_ORDER = 30
"""Highest ARX order or delay in a grid (the paper's grid goes to 12)."""
MAX_GRID_MODELS = 1_000_000
"""ARX models per identification (the paper's grid: 43,680)."""


class Range(_Strict):
    """An inclusive integer range [low, high]."""

    low: Annotated[int, Field(ge=0, le=MAX_ORDER, strict=True)]
    high: Annotated[int, Field(ge=0, le=MAX_ORDER, strict=True)]

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, value):
        if isinstance(value, (list, tuple)) and len(value) == 2:
            return {"low": value[0], "high": value[1]}
        return value

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.high < self.low:
            raise ValueError(f"high = {self.high} must be >= low = {self.low}")
        return self


class AnalysisGrid(_Strict):
    """ARX order grid (paper Fig. 4): inclusive ranges of each order."""

    n_a: Range = Range(low=1, high=7)
    n_be: Range = Range(low=1, high=8)
    n_ke: Range = Range(low=0, high=12)
    n_bx: Range = Range(low=0, high=5)
    n_kx: Range = Range(low=0, high=9)

    @model_validator(mode="after")
    def _bounded(self) -> AnalysisGrid:
        size = math.prod(r.high - r.low + 1 for r in (self.n_a, self.n_be, self.n_ke, self.n_bx, self.n_kx))
        if size > MAX_GRID_MODELS:
            raise ValueError(
                f"the grid has {size:,} order combinations; at most {MAX_GRID_MODELS:,} are allowed "
                "(the paper's grid has 43,680 models)"
            )
        return self


class Analysis(_Strict):
    resample_hz: Annotated[float, Field(gt=0, le=250, allow_inf_nan=False)] = 25.0
    grid: AnalysisGrid = AnalysisGrid()
    c_values: Annotated[list[PositiveFloat], Field(min_length=1, max_length=100)] = [
        1.0,
        3.0,
        5.0,
        10.0,
        20.0,
        30.0,
        50.0,
    ]
    """The penalties c at which reports tabulate the selected model (the full sweep is always kept)."""
    report_c: PositiveFloat = 5.0
    """The c at which one-line summaries (``hoexp demo``) state the selected model; the paper's
    optimal range is 3 < c < 10."""
