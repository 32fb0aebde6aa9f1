"""The config models of what goes into a tunnel: equipment entries per class
(placement rules, sizes, asset weights), unlabelled clutter and added classes."""

from __future__ import annotations

from types import MappingProxyType
from typing import Annotated, Any, Literal, Union

from pydantic import (
    BaseModel,
    Discriminator,
    Field,
    Tag,
    create_model,
    field_validator,
)

from .base import (
    _FLANGE_RANGE,
    _RUNG_RANGE,
    MIN_FLANGE_SPACING_M,
    MIN_RUNG_SPACING_M,
    GapRange,
    LengthRange,
    SizeRange,
    StationRange,
    _Strict,
)

# ---------------------------------------------------------------- objects
Side = Literal["left", "right", "either"]


class _Placement(_Strict):
    """Placement distances: heights lie in [0.001, 40] m, gaps in [0, 40] m, stations are ≥ 0."""

    side: Side = Field("either", description="which wall, seen walking along the centreline: left, right or either "
                                             "(random)")
    station: StationRange | None = Field(None, description="[from, to] metres along the centreline (≥ 0); null = "
                                                              "whole tunnel")
    clearance: float = Field(0.05, ge=0, le=5, description="minimum gap to other solids, metres")
    max_tries: int = Field(200, ge=1, le=100000, description="candidate positions drawn before the placement fails "
                                                             "(count)")


class PipePlacement(_Placement):
    """Where a pipe run goes: along a wall at a height."""

    height: SizeRange = Field([1.6, 2.6], description="[min, max] height of the pipe axis above the floor, metres")
    wall_gap: GapRange = Field([0.15, 0.3], description="[min, max] gap between the wall and the pipe surface, "
                                                          "metres")
    pass_through: float = Field(0.5, ge=0, le=1, description="probability (0–1) that a run ends by turning into the "
                                                             "wall")


class ValvePlacement(_Placement):
    """Valves sit on a pipe; ``side`` chooses which wall's pipes."""


class LadderPlacement(_Placement):
    """Where a ladder stands: on the floor against a wall."""

    wall_gap: GapRange = Field([0.1, 0.2], description="[min, max] gap between the wall and the ladder, metres")


class FloorPlacement(_Placement):
    """Where floor equipment stands: on the floor beside a wall."""

    wall_gap: GapRange = Field([0.15, 0.6], description="[min, max] gap between the wall and the equipment, metres")


class PipeSize(_Strict):
    """Pipe dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    diameter: SizeRange = Field([0.1, 0.3], description="[min, max] outer diameter, metres")
    length: LengthRange = Field([15.0, 40.0], description="[min, max] run length along the tunnel, metres")
    flange_spacing: _FLANGE_RANGE = Field([4.0, 6.0], description="[min, max] distance between flanges, metres "
                                                                    f"(≥ {MIN_FLANGE_SPACING_M:g})")


class ValveSize(_Strict):
    """Valve dimensions, drawn uniformly from [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    handwheel_diameter: SizeRange = Field([0.25, 0.45], description="[min, max] handwheel diameter, metres")


class LadderSize(_Strict):
    """Ladder dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    height: SizeRange = Field([2.2, 3.0], description="[min, max] ladder height, metres")
    width: SizeRange = Field([0.4, 0.55], description="[min, max] width between the stiles, metres")
    rung_spacing: _RUNG_RANGE = Field([0.25, 0.32], description="[min, max] distance between rungs, metres "
                                                                   f"(≥ {MIN_RUNG_SPACING_M:g})")


class MotorSize(_Strict):
    """Induction motor dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    length: SizeRange = Field([0.6, 1.2], description="[min, max] body length, metres")
    diameter: SizeRange = Field([0.35, 0.6], description="[min, max] body diameter, metres")


class ExchangerSize(_Strict):
    """Heat exchanger dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    length: SizeRange = Field([2.0, 3.5], description="[min, max] shell length, metres")
    diameter: SizeRange = Field([0.5, 0.8], description="[min, max] shell diameter, metres")


class PumpSize(_Strict):
    """Centrifugal pump dimensions, drawn uniformly from [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    casing_diameter: SizeRange = Field([0.4, 0.7], description="[min, max] volute casing diameter, metres")


_CLASS_DOC = "equipment class of this entry (selects its placement and size keys)"
_COUNT_DOC = "how many objects of this entry each scene variation places (count)"
_PLACEMENT_DOC = "placement rules (see the placement table of this class)"
_SIZE_DOC = "size ranges (see the size table of this class)"


_ASSETS_DOC = ("{catalogue asset name: weight ≥ 0} drawn per object ('parametric' = the class's own builder); "
               "null = the builder only")
AssetName = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,47}$")]
Weights = Annotated[dict[AssetName, Annotated[float, Field(ge=0, le=1e6)]], Field(min_length=1, max_length=64)]


class _Object(_Strict):
    count: int = Field(1, ge=0, le=10000, description=_COUNT_DOC)
    assets: Weights | None = Field(None, description=_ASSETS_DOC)

    @field_validator("assets")
    @classmethod
    def _some_weight(cls, v):
        if v is not None and sum(v.values()) <= 0:
            raise ValueError("at least one asset weight must be above 0")
        return v

    @property
    def is_builtin(self) -> bool:
        return True


def _object_model(model: str, class_name: str, placement: type[BaseModel], size: type[BaseModel]) -> type[_Object]:
    """The entry of one equipment class: ``class``, ``count``, its placement and size tables."""
    return create_model(
        model, __base__=_Object, __module__=__name__,
        cls=(Literal[class_name], Field(alias="class", description=_CLASS_DOC)),
        placement=(placement, Field(placement(), description=_PLACEMENT_DOC)),
        size=(size, Field(size(), description=_SIZE_DOC)),
    )


PipeObject = _object_model("PipeObject", "pipe", PipePlacement, PipeSize)
ValveObject = _object_model("ValveObject", "valve", ValvePlacement, ValveSize)
LadderObject = _object_model("LadderObject", "ladder", LadderPlacement, LadderSize)
MotorObject = _object_model("MotorObject", "induction_motor", FloorPlacement, MotorSize)
ExchangerObject = _object_model("ExchangerObject", "heat_exchanger", FloorPlacement, ExchangerSize)
PumpObject = _object_model("PumpObject", "centrifugal_pump", FloorPlacement, PumpSize)


# The object model of each ``class:`` value, in the order the docs list them.
CLASS_MODELS: MappingProxyType[str, type[BaseModel]] = MappingProxyType({
    "pipe": PipeObject,
    "valve": ValveObject,
    "ladder": LadderObject,
    "induction_motor": MotorObject,
    "heat_exchanger": ExchangerObject,
    "centrifugal_pump": PumpObject,
})


class AssetPlacement(_Placement):
    """Where an object of a class the trajectory adds goes; the keys its class's rule does not use are ignored."""

    wall_gap: GapRange = Field([0.15, 0.6], description="[min, max] gap between the wall and the object, metres "
                                                          "(floor, wall)")
    height: SizeRange = Field([1.0, 2.5], description="[min, max] height of the object's centre above the floor, "
                                                       "metres (wall)")
    roof_gap: GapRange = Field([0.05, 0.3], description="[min, max] gap between the roof and the object's top, "
                                                          "metres (roof)")


class AssetObject(_Object):
    """An entry of a class the trajectory adds under ``classes:``: its objects come from catalogue assets."""

    cls: AssetName = Field(alias="class", description="a class listed under classes:")
    placement: AssetPlacement = Field(AssetPlacement(), description=_PLACEMENT_DOC)

    @property
    def is_builtin(self) -> bool:
        return False


def _object_tag(v: Any) -> str:
    """The model of an objects[i] entry: its built-in class's, or the added-class model."""
    name = v.get("class") if isinstance(v, dict) else getattr(v, "cls", None)
    return name if name in CLASS_MODELS else "added"


ObjectConfig = Annotated[
    Union[tuple(Annotated[m, Tag(n)] for n, m in {**CLASS_MODELS, "added": AssetObject}.items())],
    Discriminator(_object_tag),
]


class ClutterEntry(_Strict):
    """Unlabelled clutter of one kind: in the label maps (class ``clutter``), never a COCO instance, void in
    panoptic."""

    kind: Literal["rails", "cables", "duct", "rock_bolts", "grate"] = Field(
        description="rails on the floor, cables on hangers along a wall, a ventilation duct under the roof, rock "
                    "bolts with a mesh panel on a wall, or a floor grate")
    count: int = Field(1, ge=0, le=10000, description="pieces (runs, panels, grates) per scene variation (count); 0 "
                                                      "= none, nothing computed")
    station: StationRange | None = Field(None, description="[from, to] metres along the centreline (≥ 0); null = "
                                                              "whole tunnel")
    length: LengthRange = Field([8.0, 25.0], description="[min, max] length of a run (rails, cables, duct), metres; "
                                                          "with no clear run this long in max_tries tries, runs of "
                                                          "½, ¼ and ⅛ of it are tried before the placement fails")
    side: Side = Field("either", description="which wall for cables and rock bolts: left, right or either")
    clearance: float = Field(0.02, ge=0, le=5, description="minimum gap to other solids, metres")
    max_tries: int = Field(100, ge=1, le=100000, description="candidate positions drawn before the placement fails "
                                                             "(count)")


class ClassEntry(_Strict):
    """A class the trajectory adds: objects of it come from catalogue assets of that class."""

    name: AssetName = Field(description="class name (lower case, digits, _), not a built-in one")
    color: Annotated[list[Annotated[int, Field(ge=0, le=255)]], Field(min_length=3, max_length=3)] = Field(
        description="[r, g, b] 0–255 of its panoptic category and overlays")
    placement: Literal["floor", "wall", "roof", "free"] = Field("floor", description="placement rule of its objects "
                                                                                     "(the assets' placement)")
    supercategory: str = Field("equipment", max_length=48, description="COCO supercategory")
    paints: list[Annotated[list[Annotated[float, Field(ge=0, le=1)]], Field(min_length=3, max_length=3)]] = Field(
        [], max_length=16, description="[r, g, b] 0–1 paints of untextured assets, one drawn per object; [] = "
                                       "defaults")


# the model of each objects[i] tag pydantic reports
OBJECT_TAGS = MappingProxyType({**CLASS_MODELS, "added": AssetObject})


def dotted_key(loc: tuple) -> str:
    """pydantic's error location as the YAML's dotted key (``objects[2].size.length``);
    the class tag pydantic inserts after an object's index is dropped."""
    out = ""
    after_index = False
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            after_index = True
            continue
        if not (after_index and part in OBJECT_TAGS):
            out += ("." if out else "") + str(part)
        after_index = False
    return out or "(top level)"
