"""YAML → frozen, strictly validated config (pydantic v2 models).

The YAML describes a scene and a walk: data, never a program. Loading is
strict: unknown keys, wrong types and out-of-range values are errors that name
the file and the dotted key, e.g. ``objects[2].placement.side``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .errors import ConfigError

SUPPORTED_VERSION = 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, populate_by_name=True)


FloatRange = Annotated[list[float], Field(min_length=2, max_length=2)]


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
class CameraConfig(_Strict):
    width: int = Field(640, ge=1, le=8192, description="image width, pixels")
    height: int = Field(480, ge=1, le=8192, description="image height, pixels")
    hfov_deg: float = Field(90.0, ge=5.0, le=170.0, description="horizontal field of view")
    grid: Annotated[list[Annotated[int, Field(ge=1, le=8192)]], Field(min_length=2, max_length=2)] | None = Field(
        None, description="[columns, rows] of the ray grid; null = image size"
    )
    supersample: int = Field(1, ge=1, le=8, description="s×s rays per grid cell, majority label (and coverage)")
    max_depth_m: float = Field(60.0, gt=0, le=1e4, description="view range: hits beyond this z-depth are misses in every map")
    depth_scale: float = Field(1000.0, gt=0, description="depth PNG units per metre")


# ---------------------------------------------------------------- tunnel
class ProfileConfig(_Strict):
    shape: Literal["arched", "rectangular"] = "arched"
    width: float = Field(5.0, ge=1.0, le=40.0)
    height: float = Field(4.5, ge=1.0, le=40.0)
    wall_height: float | None = Field(None, gt=0, description="arched: height of the springline; default 0.65 × height")
    segments: int = Field(16, ge=2, le=128, description="polygon segments of the arch")


class TunnelConfig(_Strict):
    centreline: Annotated[
        list[Annotated[list[float], Field(min_length=3, max_length=3)]], Field(min_length=2)
    ] = Field(description="control points [x, y, z] in metres, floor centre line")
    profile: ProfileConfig = ProfileConfig()
    sample_spacing: float = Field(0.25, ge=0.01, le=5.0, description="metres between sweep rings")
    texture_scale_m: float = Field(2.0, gt=0, description="metres per texture repeat (UVs)")
    cull_segment_m: float | None = Field(
        25.0, gt=0, description="raycast only the stretches of this length the camera can see within max_depth_m; null = all"
    )


# ---------------------------------------------------------------- objects
Side = Literal["left", "right", "either"]


class _Placement(_Ranged):
    side: Side = "either"
    station: FloatRange | None = Field(None, description="[from, to] metres along the centreline; null = whole tunnel")
    clearance: float = Field(0.05, ge=0, le=5, description="minimum gap to other solids, metres")
    max_tries: int = Field(200, ge=1, le=100000)


class PipePlacement(_Placement):
    height: FloatRange = [1.6, 2.6]
    wall_gap: FloatRange = [0.15, 0.3]
    pass_through: float = Field(0.5, ge=0, le=1, description="probability that a run ends by turning into the wall")


class ValvePlacement(_Placement):
    """Valves sit on a pipe; ``side`` chooses which wall's pipes."""


class LadderPlacement(_Placement):
    wall_gap: FloatRange = [0.1, 0.2]


class FloorPlacement(_Placement):
    wall_gap: FloatRange = [0.15, 0.6]


class PipeSize(_Ranged):
    diameter: FloatRange = [0.1, 0.3]
    length: FloatRange = [15.0, 40.0]
    flange_spacing: FloatRange = [4.0, 6.0]


class ValveSize(_Ranged):
    handwheel_diameter: FloatRange = [0.25, 0.45]


class LadderSize(_Ranged):
    height: FloatRange = [2.2, 3.0]
    width: FloatRange = [0.4, 0.55]
    rung_spacing: FloatRange = [0.25, 0.32]


class MotorSize(_Ranged):
    length: FloatRange = [0.6, 1.2]
    diameter: FloatRange = [0.35, 0.6]


class ExchangerSize(_Ranged):
    length: FloatRange = [2.0, 3.5]
    diameter: FloatRange = [0.5, 0.8]


class PumpSize(_Ranged):
    casing_diameter: FloatRange = [0.4, 0.7]


class _Object(_Strict):
    count: int = Field(1, ge=0, le=10000)


class PipeObject(_Object):
    cls: Literal["pipe"] = Field(alias="class")
    placement: PipePlacement = PipePlacement()
    size: PipeSize = PipeSize()


class ValveObject(_Object):
    cls: Literal["valve"] = Field(alias="class")
    placement: ValvePlacement = ValvePlacement()
    size: ValveSize = ValveSize()


class LadderObject(_Object):
    cls: Literal["ladder"] = Field(alias="class")
    placement: LadderPlacement = LadderPlacement()
    size: LadderSize = LadderSize()


class MotorObject(_Object):
    cls: Literal["induction_motor"] = Field(alias="class")
    placement: FloorPlacement = FloorPlacement()
    size: MotorSize = MotorSize()


class ExchangerObject(_Object):
    cls: Literal["heat_exchanger"] = Field(alias="class")
    placement: FloorPlacement = FloorPlacement()
    size: ExchangerSize = ExchangerSize()


class PumpObject(_Object):
    cls: Literal["centrifugal_pump"] = Field(alias="class")
    placement: FloorPlacement = FloorPlacement()
    size: PumpSize = PumpSize()


ObjectConfig = Annotated[
    Union[PipeObject, ValveObject, LadderObject, MotorObject, ExchangerObject, PumpObject],
    Field(discriminator="cls"),
]


# ---------------------------------------------------------------- walk
class StepConfig(_Strict):
    frequency_hz: float = Field(1.8, ge=0, le=5, description="steps per second")
    bob_vertical_m: float = Field(0.02, ge=0, le=0.2)
    bob_lateral_m: float = Field(0.015, ge=0, le=0.2)


class HeadConfig(_Strict):
    """Yaw/pitch/roll as damped second-order processes driven by white noise."""

    yaw_deg: float = Field(4.0, ge=0, le=90, description="stationary standard deviation")
    pitch_deg: float = Field(2.5, ge=0, le=90)
    roll_deg: float = Field(1.0, ge=0, le=90)
    natural_frequency_hz: float = Field(0.4, gt=0, le=1e4)
    damping: float = Field(0.8, gt=0, le=100)


class TrajectoryConfig(_Strict):
    frames: int = Field(100, ge=1, le=10_000_000)
    fps: float = Field(1.5, gt=0, le=1000, description="frames per second of walking time")
    speed_mps: float = Field(1.2, ge=0, le=10)
    start_station: float = Field(2.0, ge=0, description="metres along the centreline")
    eye_height: float = Field(1.65, gt=0, le=10)
    lateral_offset: float = Field(0.0, ge=-20, le=20, description="metres left (+) of the centre line")
    step: StepConfig = StepConfig()
    head: HeadConfig = HeadConfig()


class LightingConfig(_Ranged):
    """Underground lighting, drawn per scene variation (Filament's physical units)."""

    cap_lamp_intensity: FloatRange = Field([1.5e8, 4.0e8], description="cap lamp (spot at the camera), candela-like units")
    lamp_spacing_m: FloatRange = Field([14.0, 26.0], description="metres between tunnel lamps, alternating walls")
    lamp_intensity: FloatRange = Field([0.5e7, 4.0e7], description="tunnel lamp intensity, per lamp")
    lamp_kelvin: FloatRange = Field([2700.0, 6000.0], description="colour temperature per lamp")
    ambient: FloatRange = Field([1.0e4, 4.0e4], description="indirect (ambient) light intensity")
    dim_probability: float = Field(0.3, ge=0, le=1, description="chance that a variation is dim (all lights × dim_factor)")
    dim_factor: float = Field(0.35, gt=0, le=1)


class OutputsConfig(_Strict):
    rgb: bool = Field(False, description="render RGB with Open3D's offscreen renderer")
    labels: bool = True
    depth: bool = True
    normals: bool = False
    coverage: bool = Field(False, description="soft labels: uint8 share of supersamples on the label (needs camera.supersample > 1)")
    coco: bool = True
    panoptic: bool = True
    polygons: bool = Field(False, description="COCO polygons for hole-free masks instead of RLE")
    meshes: bool = True
    min_area_px: int = Field(4, ge=1, description="instances with fewer visible pixels are not annotated")
    png_compression: int = Field(1, ge=0, le=3, description="ISA-L deflate level of the PNGs: 0 fastest … 3 smallest (pixels are lossless at every level)")


class Config(_Strict):
    version: int
    seed: int = Field(0, ge=0, le=2**63 - 1)
    variations: int = Field(1, ge=1, le=100000)
    camera: CameraConfig = CameraConfig()
    tunnel: TunnelConfig
    objects: list[ObjectConfig] = []
    trajectory: TrajectoryConfig = TrajectoryConfig()
    lighting: LightingConfig = LightingConfig()
    outputs: OutputsConfig = OutputsConfig()

    @property
    def grid(self) -> tuple[int, int]:
        """(columns, rows) of the ray grid."""
        g = self.camera.grid
        return (self.camera.width, self.camera.height) if g is None else (g[0], g[1])


# ---------------------------------------------------------------- loading
def _dotted(loc: tuple) -> str:
    out = ""
    skip_tag = False
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            skip_tag = out.startswith("objects")
            continue
        if skip_tag and part in _CLASS_MODELS:
            skip_tag = False
            continue
        skip_tag = False
        out += ("." if out else "") + str(part)
    return out or "(top level)"


_CLASS_MODELS = {
    "pipe": PipeObject,
    "valve": ValveObject,
    "ladder": LadderObject,
    "induction_motor": MotorObject,
    "heat_exchanger": ExchangerObject,
    "centrifugal_pump": PumpObject,
}


def _allowed_keys(loc: tuple) -> list[str] | None:
    """Field names valid at the parent of ``loc`` (for unknown-key messages)."""
    model: Any = Config
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        if part in _CLASS_MODELS and model is Config.model_fields["objects"]:
            model = _CLASS_MODELS[part]
            continue
        if isinstance(model, type) and issubclass(model, BaseModel):
            field = model.model_fields.get(part)
            if field is None:
                return None
            ann = field.annotation
            if part == "objects":
                model = field
                continue
            model = _first_model(ann)
        else:
            return None
    if isinstance(model, type) and issubclass(model, BaseModel):
        return sorted(f.alias or n for n, f in model.model_fields.items())
    return None


def _first_model(ann: Any) -> Any:
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in getattr(ann, "__args__", ()):
        m = _first_model(a)
        if m is not None:
            return m
    return None


def _short(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def format_validation_error(path: str, err: ValidationError) -> str:
    errors = err.errors()
    e = errors[0]
    key = _dotted(tuple(e["loc"]))
    if e["type"] == "extra_forbidden":
        allowed = _allowed_keys(tuple(e["loc"]))
        msg = "unknown key" + (f"; expected one of: {', '.join(allowed)}" if allowed else "")
    elif e["type"] == "missing":
        msg = "required key is missing"
    else:
        msg = e["msg"][0].lower() + e["msg"][1:]
        if e["type"] not in ("union_tag_invalid",):
            msg += f"; got {_short(e.get('input'))}"
    more = f" (+{len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})" if len(errors) > 1 else ""
    return f"{path}: {key}: {msg}{more}"


def config_error(path: str, key: str, msg: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {msg}")


def parse_config(data: Any, path: str = "<config>") -> Config:
    """Validate a plain dict (as from ``yaml.safe_load``) into a frozen Config."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: (top level): expected a mapping of keys, got {type(data).__name__}")
    if "version" not in data:
        raise ConfigError(f"{path}: version: required key is missing; add 'version: {SUPPORTED_VERSION}' at the top")
    if data["version"] != SUPPORTED_VERSION:
        raise ConfigError(
            f"{path}: version: this mine_o3d reads version {SUPPORTED_VERSION}; got {_short(data['version'])}"
        )
    try:
        cfg = Config.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_validation_error(path, err)) from None
    _cross_checks(cfg, path)
    return cfg


def _cross_checks(cfg: Config, path: str) -> None:
    cam = cfg.camera
    top = cam.max_depth_m * cam.depth_scale
    if cfg.outputs.depth and top > 65535:
        raise config_error(
            path,
            "camera.max_depth_m",
            f"max_depth_m × depth_scale = {top:g} does not fit a uint16 depth PNG (≤ 65535); "
            f"lower max_depth_m to ≤ {65535 / cam.depth_scale:g} or depth_scale",
        )
    prof = cfg.tunnel.profile
    if prof.shape == "arched":
        wh = prof.wall_height if prof.wall_height is not None else 0.65 * prof.height
        if wh >= prof.height:
            raise config_error(path, "tunnel.profile.wall_height", f"must be below height ({prof.height}); got {wh}")
        if prof.height - wh > prof.width / 2 + 1e-9:
            raise config_error(
                path,
                "tunnel.profile.wall_height",
                f"the arch rise (height − wall_height = {prof.height - wh:g}) exceeds half the width "
                f"({prof.width / 2:g}); raise wall_height to ≥ {prof.height - prof.width / 2:g}",
            )
    elif prof.wall_height is not None:
        raise config_error(path, "tunnel.profile.wall_height", "only applies to shape: arched; remove it")
    if cfg.trajectory.eye_height >= prof.height:
        raise config_error(
            path, "trajectory.eye_height", f"must be below the tunnel height ({prof.height} m); got {cfg.trajectory.eye_height}"
        )
    if abs(cfg.trajectory.lateral_offset) >= prof.width / 2:
        raise config_error(
            path, "trajectory.lateral_offset", f"must lie within the half-width ({prof.width / 2} m); got {cfg.trajectory.lateral_offset}"
        )
    if not any(o.cls == "pipe" and o.count > 0 for o in cfg.objects):
        for i, o in enumerate(cfg.objects):
            if o.cls == "valve" and o.count > 0:
                raise config_error(path, f"objects[{i}].class", "valves sit on pipes, but no pipe is configured; add a pipe entry")
    if cfg.outputs.coverage and cfg.camera.supersample == 1:
        raise config_error(path, "outputs.coverage", "needs camera.supersample > 1 (with one ray per cell the coverage is 0 or 1)")
    gx, gy = cfg.grid
    if gx * gy * cfg.camera.supersample**2 > 4096 * 4096:
        raise config_error(path, "camera.grid", f"{gx}×{gy} rays per frame exceeds the 4096×4096 limit")


def load_config(path: str | Path, overrides: dict | None = None) -> Config:
    """Read and validate a trajectory YAML file.

    overrides : {dotted.key: value} applied to the raw data before validation
    (the CLI's --frames/--seed), so they get the same checks as the file.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such file; pass --trajectory pointing at a YAML file (e.g. trajectories/tunnel.yaml)")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{p}{where}: YAML syntax error: {problem}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    if isinstance(data, dict) and overrides:
        for dotted, value in overrides.items():
            node = data
            *parents, leaf = dotted.split(".")
            for k in parents:
                node = node.setdefault(k, {})
                if not isinstance(node, dict):
                    raise ConfigError(f"{p}: {dotted}: cannot override inside a non-mapping")
            node[leaf] = value
    return parse_config(data, str(p))


def resolved_dict(cfg: Config) -> dict:
    """The config with every default filled in, as written to the manifest."""
    return cfg.model_dump(mode="json", by_alias=True)
