"""The building blocks of the config models: strict frozen models, and the
bounded [min, max] ranges every size, gap and spacing uses."""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
)

SUPPORTED_VERSION = 1


class _Strict(BaseModel):
    # allow_inf_nan=False: a NaN/Inf in the YAML (.nan, .inf) is an error, never a value
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, populate_by_name=True, allow_inf_nan=False)


# Bounds of the [min, max] ranges: every size or distance is at least 1 mm (a zero or negative one
# builds nothing, or divides by zero) and at most the largest profile; spacings have a floor that
# keeps the part count of one object small (rungs per ladder, flanges per metre of pipe).
MIN_SIZE_M = 0.001
MAX_SIZE_M = 40.0
MIN_RUNG_SPACING_M = 0.1
MIN_FLANGE_SPACING_M = 0.5
MIN_LAMP_SPACING_M = 1.0
MAX_LENGTH_M = 1e6


def bounded_range(lo: float, hi: float) -> Any:
    """A [min, max] range whose two bounds must lie in [lo, hi]."""

    def within(v: list[float]) -> list[float]:
        if not all(lo <= x <= hi for x in v):
            raise ValueError(f"each bound must lie in [{lo:g}, {hi:g}], got {v}")
        return v

    return Annotated[list[float], Field(min_length=2, max_length=2), AfterValidator(within)]


SizeRange = bounded_range(MIN_SIZE_M, MAX_SIZE_M)
GapRange = bounded_range(0.0, MAX_SIZE_M)  # a gap may be 0: flush against the wall or roof
LengthRange = bounded_range(MIN_SIZE_M, MAX_LENGTH_M)
StationRange = bounded_range(0.0, MAX_LENGTH_M)
IntensityRange = bounded_range(0.0, 1e12)  # light intensities ≥ 0 (0 = that light off)
_RUNG_RANGE = bounded_range(MIN_RUNG_SPACING_M, MAX_SIZE_M)
_FLANGE_RANGE = bounded_range(MIN_FLANGE_SPACING_M, MAX_LENGTH_M)
_LAMP_RANGE = bounded_range(MIN_LAMP_SPACING_M, MAX_LENGTH_M)
_KELVIN_RANGE = bounded_range(1000.0, 40000.0)


def _ordered(v: list[float]) -> list[float]:
    if not all(math.isfinite(x) for x in v):
        raise ValueError("range bounds must be finite numbers")
    if v[0] > v[1]:
        raise ValueError(f"range must be [min, max] with min <= max, got {v}")
    return v


class _Ranged(_Strict):
    """Models whose list-of-two fields are [min, max] ranges."""

    @field_validator("*", mode="after")
    @classmethod
    def _check_ranges(cls, v: Any) -> Any:
        if isinstance(v, list) and len(v) == 2 and all(isinstance(x, float) for x in v):
            return _ordered(v)
        return v
