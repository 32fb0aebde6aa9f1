"""The config models: every key of a trajectory YAML, its type, default,
range and meaning (docs/config.md is generated from these descriptions).

Models are strict and frozen: unknown keys, wrong types, out-of-range and
non-finite numbers are refused, so a validated Config never carries NaN/Inf.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    create_model,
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


# ---------------------------------------------------------------- camera
_PRESET = "; null = the preset's (mine_o3d/sensors.py)"


class DepthSensorConfig(_Strict):
    """The depth sensor whose output ``depth/`` holds (mine_o3d/sensors.py); with any
    model but ``ideal`` the raycast depth is kept beside it in ``depth_gt/``."""

    model: Literal["ideal", "structured_light", "time_of_flight", "active_stereo"] = Field(
        "ideal", description="ideal (the raycast z-depth) or a preset: structured_light, time_of_flight, active_stereo")
    min_range_m: float | None = Field(None, ge=0, le=1e4, description="nearest return, metres" + _PRESET)
    max_range_m: float | None = Field(None, gt=0, le=1e4, description="farthest return, metres" + _PRESET)
    baseline_m: float | None = Field(None, gt=0, le=10, description="disparity sensors: baseline, metres" + _PRESET)
    disparity_std_px: float | None = Field(None, ge=0, le=10, description="disparity sensors: disparity noise std, "
                                                                          "pixels of the depth grid" + _PRESET)
    disparity_step_px: float | None = Field(None, ge=0, le=10, description="disparity sensors: disparity "
                                                                           "quantisation step, pixels" + _PRESET)
    range_std_m: float | None = Field(None, ge=0, le=10, description="time of flight: noise std at zero range, "
                                                                     "metres" + _PRESET)
    range_std_per_m: float | None = Field(None, ge=0, le=1, description="time of flight: noise std growth, metres "
                                                                        "per metre of z-depth" + _PRESET)
    grazing_deg: float | None = Field(None, gt=0, le=90, description="no return beyond this angle between ray and "
                                                                     "surface normal, degrees" + _PRESET)
    dark_level: float | None = Field(None, ge=0, le=1, description="grey level (0–1) of the RGB below which "
                                                                   "returns may drop, unitless" + _PRESET)
    dark_dropout: float | None = Field(None, ge=0, le=1, description="probability (0–1) of losing a dark pixel's "
                                                                     "return (needs outputs.rgb)" + _PRESET)
    edge_jump: float | None = Field(None, gt=0, le=10, description="a depth edge is a jump over this share of z, "
                                                                   "unitless" + _PRESET)
    edge_px: int | None = Field(None, ge=1, le=16, description="width of the band at a depth edge, pixels" + _PRESET)
    edge_dropout: float | None = Field(None, ge=0, le=1, description="probability (0–1) of losing an edge pixel"
                                                                     + _PRESET)
    flying: float | None = Field(None, ge=0, le=1, description="probability (0–1) that an edge pixel flies between "
                                                               "the two surfaces" + _PRESET)
    dropout: float | None = Field(None, ge=0, le=1, description="probability (0–1) of losing any return" + _PRESET)


class CameraConfig(_Strict):
    """The pinhole camera: image size, field of view, ray grid and depth encoding."""

    width: int = Field(640, ge=1, le=8192, description="image width, pixels")
    height: int = Field(480, ge=1, le=8192, description="image height, pixels")
    hfov_deg: float = Field(90.0, ge=5.0, le=170.0, description="horizontal field of view, degrees")
    grid: Annotated[list[Annotated[int, Field(ge=1, le=8192)]], Field(min_length=2, max_length=2)] | None = Field(
        None, description="[columns, rows] of the ray grid, rays; null = image size"
    )
    supersample: int = Field(1, ge=1, le=8, description="s×s rays per grid cell (count), majority label (and coverage)")
    max_depth_m: float = Field(60.0, gt=0, le=1e4, description="view range, metres: hits beyond this z-depth are "
                                                               "misses in every map")
    depth_scale: float = Field(1000.0, ge=1, le=1e6, description="depth PNG units per metre (1000 = "
                                                                        "millimetres), 1 to 10⁶")
    depth_sensor: DepthSensorConfig = Field(DepthSensorConfig(), description="the depth sensor's model and "
                                                                             "parameters (see camera.depth_sensor)")


# ---------------------------------------------------------------- tunnel
class ProfileConfig(_Strict):
    """The tunnel's cross-section, swept along the centreline."""

    shape: Literal["arched", "rectangular"] = Field("arched", description="cross-section: vertical walls under a "
                                                                          "circular arch, or a rectangle")
    width: float = Field(5.0, ge=1.0, le=40.0, description="floor width wall to wall, metres")
    height: float = Field(4.5, ge=1.0, le=40.0, description="floor to the top of the roof, metres")
    wall_height: float | None = Field(None, gt=0, description="arched: height of the springline, metres; default 0.65 "
                                                              "× height")
    segments: int = Field(16, ge=2, le=128, description="polygon segments of the arch (count)")


class TunnelConfig(_Strict):
    """The tunnel: a centreline through control points and the profile swept along it."""

    centreline: Annotated[
        list[Annotated[list[float], Field(min_length=3, max_length=3)]], Field(min_length=2)
    ] = Field(description="control points [x, y, z] in metres, floor centre line")
    profile: ProfileConfig = Field(ProfileConfig(), description="cross-section of the opening (see tunnel.profile)")
    sample_spacing: float = Field(0.25, ge=0.01, le=5.0, description="metres between sweep rings")
    texture_scale_m: float = Field(2.0, gt=0, description="metres per texture repeat (UVs)")
    cull_segment_m: float | None = Field(
        25.0, ge=1, le=MAX_LENGTH_M, description="metres (≥ 1): raycast only the stretches of this length the "
                                                 "camera can see within max_depth_m; null = all"
    )


# ---------------------------------------------------------------- objects
Side = Literal["left", "right", "either"]


class _Placement(_Ranged):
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


class PipeSize(_Ranged):
    """Pipe dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    diameter: SizeRange = Field([0.1, 0.3], description="[min, max] outer diameter, metres")
    length: LengthRange = Field([15.0, 40.0], description="[min, max] run length along the tunnel, metres")
    flange_spacing: _FLANGE_RANGE = Field([4.0, 6.0], description="[min, max] distance between flanges, metres "
                                                                    f"(≥ {MIN_FLANGE_SPACING_M:g})")


class ValveSize(_Ranged):
    """Valve dimensions, drawn uniformly from [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    handwheel_diameter: SizeRange = Field([0.25, 0.45], description="[min, max] handwheel diameter, metres")


class LadderSize(_Ranged):
    """Ladder dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    height: SizeRange = Field([2.2, 3.0], description="[min, max] ladder height, metres")
    width: SizeRange = Field([0.4, 0.55], description="[min, max] width between the stiles, metres")
    rung_spacing: _RUNG_RANGE = Field([0.25, 0.32], description="[min, max] distance between rungs, metres "
                                                                   f"(≥ {MIN_RUNG_SPACING_M:g})")


class MotorSize(_Ranged):
    """Induction motor dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    length: SizeRange = Field([0.6, 1.2], description="[min, max] body length, metres")
    diameter: SizeRange = Field([0.35, 0.6], description="[min, max] body diameter, metres")


class ExchangerSize(_Ranged):
    """Heat exchanger dimensions, each drawn uniformly from its [min, max] Every bound lies in [0.001, 40] m
    unless its key says otherwise: a zero size builds nothing."""

    length: SizeRange = Field([2.0, 3.5], description="[min, max] shell length, metres")
    diameter: SizeRange = Field([0.5, 0.8], description="[min, max] shell diameter, metres")


class PumpSize(_Ranged):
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
CLASS_MODELS: dict[str, type[BaseModel]] = {
    "pipe": PipeObject,
    "valve": ValveObject,
    "ladder": LadderObject,
    "induction_motor": MotorObject,
    "heat_exchanger": ExchangerObject,
    "centrifugal_pump": PumpObject,
}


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


class ClutterEntry(_Ranged):
    """Unlabelled clutter of one kind: in the label maps (class ``clutter``), never a COCO instance, void in
    panoptic."""

    kind: Literal["rails", "cables", "duct", "rock_bolts", "grate"] = Field(
        description="rails on the floor, cables on hangers along a wall, a ventilation duct under the roof, rock "
                    "bolts with a mesh panel on a wall, or a floor grate")
    count: int = Field(1, ge=0, le=10000, description="pieces (runs, panels, grates) per scene variation (count); 0 "
                                                      "= none, nothing computed")
    station: StationRange | None = Field(None, description="[from, to] metres along the centreline (≥ 0); null = "
                                                              "whole tunnel")
    length: LengthRange = Field([8.0, 25.0], description="[min, max] length of a run (rails, cables, duct), metres")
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


# ---------------------------------------------------------------- walk
class StepConfig(_Strict):
    """The walker's steps: head bob at the step frequency."""

    frequency_hz: float = Field(1.8, ge=0, le=5, description="steps per second, Hz")
    bob_vertical_m: float = Field(0.02, ge=0, le=0.2, description="vertical head bob amplitude, metres")
    bob_lateral_m: float = Field(0.015, ge=0, le=0.2, description="sideways head sway amplitude, metres")


class HeadConfig(_Strict):
    """Yaw/pitch/roll as damped second-order processes driven by white noise."""

    yaw_deg: float = Field(4.0, ge=0, le=90, description="stationary standard deviation of yaw, degrees")
    pitch_deg: float = Field(2.5, ge=0, le=90, description="stationary standard deviation of pitch, degrees")
    roll_deg: float = Field(1.0, ge=0, le=90, description="stationary standard deviation of roll, degrees")
    natural_frequency_hz: float = Field(0.4, gt=0, le=1e4, description="natural frequency of the head motion, Hz")
    damping: float = Field(0.8, gt=0, le=100, description="damping ratio of the head motion (1 = critical), unitless")


class TrajectoryConfig(_Strict):
    """The walk: frames sampled from a head walking along the centreline."""

    frames: int = Field(100, ge=1, le=10_000_000, description="frames per scene variation (count)")
    fps: float = Field(1.5, gt=0, le=1000, description="frames per second of walking time, Hz")
    speed_mps: float = Field(1.2, ge=0, le=10, description="walking speed, metres per second")
    start_station: float = Field(2.0, ge=0, description="where the walk starts, metres along the centreline")
    eye_height: float = Field(1.65, gt=0, le=10, description="camera height above the floor, metres")
    lateral_offset: float = Field(0.0, ge=-20, le=20, description="metres left (+) of the centre line")
    step: StepConfig = Field(StepConfig(), description="step frequency and head bob (see trajectory.step)")
    head: HeadConfig = Field(HeadConfig(), description="random head turning (see trajectory.head)")


class LightingConfig(_Ranged):
    """Underground lighting, drawn per scene variation (Filament's physical units)."""

    cap_lamp_intensity: IntensityRange = Field([1.5e8, 4.0e8], description="cap lamp (spot at the camera), "
                                                                           "candela-like units")
    lamp_spacing_m: _LAMP_RANGE = Field([14.0, 26.0], description="metres between tunnel lamps, alternating walls "
                                                                  f"(min ≥ {MIN_LAMP_SPACING_M:g}, max ≥ 2)")
    lamp_intensity: IntensityRange = Field([0.5e7, 4.0e7], description="tunnel lamp intensity per lamp, "
                                                                           "candela-like units")
    lamp_kelvin: _KELVIN_RANGE = Field([2700.0, 6000.0], description="colour temperature per lamp, kelvin (1000 to "
                                                                    "40000)")
    ambient: IntensityRange = Field([1.0e4, 4.0e4], description="indirect (ambient) light intensity, Filament units")
    dim_probability: float = Field(0.3, ge=0, le=1, description="chance (0–1) that a variation is dim (all lights × "
                                                                "dim_factor)")
    dim_factor: float = Field(0.35, gt=0, le=1, description="multiplier (0–1] of every light in a dim variation")


class OutputsConfig(_Strict):
    """Which files a run writes."""

    rgb: bool = Field(False, description="render RGB with Open3D's offscreen renderer (true/false)")
    labels: bool = Field(True, description="write class and instance label PNGs (true/false)")
    depth: bool = Field(True, description="write z-depth PNGs in camera.depth_scale units (true/false)")
    normals: bool = Field(False, description="write surface normal PNGs (true/false)")
    coverage: bool = Field(False, description="soft labels: uint8 share of supersamples on the label (needs "
                                              "camera.supersample > 1)")
    coco: bool = Field(True, description="write COCO instances.json (true/false)")
    panoptic: bool = Field(True, description="write COCO panoptic PNGs and JSON (true/false)")
    polygons: bool = Field(False, description="COCO polygons for hole-free masks instead of RLE (true/false)")
    meshes: bool = Field(True, description="write each scene variation's meshes (true/false)")
    min_area_px: int = Field(4, ge=1, description="instances with fewer visible pixels are not annotated, pixels")
    png_compression: int = Field(1, ge=0, le=3, description="ISA-L deflate level of the PNGs: 0 fastest … 3 smallest "
                                                            "(pixels are lossless at every level)")


class Config(_Strict):
    """A whole trajectory YAML: one scene description and one walk."""

    version: int = Field(description=f"file format version; this mine_o3d reads {SUPPORTED_VERSION}")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of every random draw (scene, walk, looks), integer ≥ 0")
    variations: int = Field(1, ge=1, le=100000, description="scene variations drawn from this description (count)")
    camera: CameraConfig = Field(CameraConfig(), description="image size and camera (see camera)")
    tunnel: TunnelConfig = Field(description="centreline and cross-section (see tunnel)")
    catalogues: list[str] = Field([], max_length=32, description="asset catalogue files relative to this file's "
                                                                 "folder, besides assets/catalogue.yaml")
    classes: list[ClassEntry] = Field([], max_length=200, description="classes this trajectory adds (see classes[i])")
    objects: list[ObjectConfig] = Field([], description="equipment entries, each with a class (see objects[i] by "
                                                        "class)")
    clutter: list[ClutterEntry] = Field([], max_length=100, description="unlabelled clutter entries (see "
                                                                        "clutter[i])")
    trajectory: TrajectoryConfig = Field(TrajectoryConfig(), description="the walk (see trajectory)")
    lighting: LightingConfig = Field(LightingConfig(), description="RGB lighting ranges (see lighting)")
    outputs: OutputsConfig = Field(OutputsConfig(), description="which files a run writes (see outputs)")

    _library: Any = PrivateAttr(None)  # the loaded assets (mine_o3d.library.AssetLibrary), set by parse_config

    @property
    def library(self):
        """The assets the entries use, loaded when the config was parsed."""
        return self._library

    @property
    def grid(self) -> tuple[int, int]:
        """(columns, rows) of the ray grid."""
        g = self.camera.grid
        return (self.camera.width, self.camera.height) if g is None else (g[0], g[1])
