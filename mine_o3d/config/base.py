"""The building blocks of the config models: strict frozen models, and the
bounded [min, max] ranges every size, gap and spacing uses."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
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


@dataclass(frozen=True)
class RangeBounds:
    """The mark every [min, max] range type carries (tests find the range keys by it): where each bound may
    lie, in [lo, hi], or (lo, hi] when ``lo_open``."""

    lo: float
    hi: float
    lo_open: bool = False

    def holds(self, x: float) -> bool:
        return (self.lo < x if self.lo_open else self.lo <= x) and x <= self.hi


def bounded_range(lo: float, hi: float, lo_open: bool = False) -> Any:
    """A [min, max] range: two numbers, min <= max, each in [lo, hi] ((lo, hi] with ``lo_open``). The one
    type of every range key of the config and catalogue models, so each refuses a reversed range."""
    bounds = RangeBounds(lo, hi, lo_open)

    def check(v: list[float]) -> list[float]:
        if not all(bounds.holds(x) for x in v):
            raise ValueError(f"each bound must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v}")
        if v[0] > v[1]:
            raise ValueError(f"range must be [min, max] with min <= max, got {v}; swap the two values")
        return v

    return Annotated[list[float], Field(min_length=2, max_length=2), bounds, AfterValidator(check)]


SizeRange = bounded_range(MIN_SIZE_M, MAX_SIZE_M)
GapRange = bounded_range(0.0, MAX_SIZE_M)  # a gap may be 0: flush against the wall or roof
LengthRange = bounded_range(MIN_SIZE_M, MAX_LENGTH_M)
StationRange = bounded_range(0.0, MAX_LENGTH_M)
IntensityRange = bounded_range(0.0, 1e12)  # light intensities ≥ 0 (0 = that light off)
_RUNG_RANGE = bounded_range(MIN_RUNG_SPACING_M, MAX_SIZE_M)
_FLANGE_RANGE = bounded_range(MIN_FLANGE_SPACING_M, MAX_LENGTH_M)
_LAMP_RANGE = bounded_range(MIN_LAMP_SPACING_M, MAX_LENGTH_M)
_KELVIN_RANGE = bounded_range(1000.0, 40000.0)

