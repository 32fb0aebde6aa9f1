"""The config models: every key of a trajectory YAML, its type, default,
range and meaning (docs/config.md is generated from these descriptions).

Models are strict and frozen: unknown keys, wrong types, out-of-range and
non-finite numbers are refused, so a validated Config never carries NaN/Inf.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Annotated, Any, Literal, get_args

from pydantic import (
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_serializer,
)

from ..core.classes import THING_NAMES
from .base import (
    _KELVIN_RANGE,
    _LAMP_RANGE,
    MAX_LENGTH_M,
    MIN_LAMP_SPACING_M,
    SUPPORTED_VERSION,
    IntensityRange,
    _Strict,
)
from .imu import ImuConfig
from .lidar import LidarConfig
from .looks import RandomiseConfig, RockConfig
from .objects import ClassEntry, ClutterEntry, ObjectConfig
from .reading import quote
from .render import RenderConfig

BuiltinThing = Literal[THING_NAMES]  # the built-in equipment classes (mine_o3d/core/classes.py), by name

# ---------------------------------------------------------------- camera
_PRESET = "; null = the preset's (mine_o3d/sensors/depth.py)"


class DepthSensorConfig(_Strict):
    """The depth sensor whose output ``depth/`` holds (mine_o3d/sensors/depth.py); with any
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


class SensorConfig(_Strict):
    """What the RGB camera makes of the rendered light (mine_o3d/sensors/camera.py): every effect
    is off at its default, and all off leave the renderer's image byte for byte."""

    exposure_s: float = Field(0.0, ge=0, le=1, description="exposure time, seconds: motion blur from the camera's "
                                                           "velocity over it; 0 = no blur")
    ev: float = Field(0.0, ge=-10, le=10, description="exposure shift, stops (light × 2^ev before the sensor); 0 = "
                                                      "as rendered")
    gain_db: float = Field(0.0, ge=0, le=48, description="gain after read-out, decibels of signal (× 10^(dB/20): "
                                                         "amplifies the noise too); 0 = unity")
    white_balance: Annotated[list[Annotated[float, Field(gt=0, le=16)]], Field(min_length=3, max_length=3)] | None = (
        Field(None, description="[r, g, b] gains after read-out, unitless (0 < g ≤ 16); null = none"))
    vignetting: float = Field(0.0, ge=0, le=1, description="share (0–1) of the cos⁴ fall-off of light toward the "
                                                           "corners; 0 = none, 1 = the full cos⁴ law")
    full_well_e: float = Field(0.0, ge=0, le=1e7, description="electrons at full scale: photon shot noise (variance "
                                                              "= electrons); 0 = no sensor noise")
    read_noise_e: float = Field(0.0, ge=0, le=1e4, description="read noise, electrons rms (needs full_well_e > 0)")
    gamma: float = Field(0.0, ge=0, le=5, description="encoding exponent: pixel = light^(1/gamma), e.g. 2.2; 0 = "
                                                      "linear, as the renderer writes")


class HazeConfig(_Strict):
    """Dust in the air (mine_o3d/sensors/camera.py): light from a surface at distance r along the ray
    is attenuated by exp(−density·r), and the dust lit by the cap lamp adds airlight."""

    density_per_m: float = Field(0.0, ge=0, le=10, description="extinction coefficient, 1/metres; 0 = no haze")
    airlight: float = Field(0.0, ge=0, le=1, description="linear brightness (0–1 of full scale) of thick haze in the "
                                                         "middle of the cap lamp's beam; 0 = attenuation only")


class CameraConfig(_Strict):
    """The camera: image size, field of view, lens distortion, ray grid and depth encoding."""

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
    distortion: Annotated[list[Annotated[float, Field(ge=-100, le=100)]], Field(min_length=5, max_length=5)] | None = (
        Field(None, description="lens distortion [k1, k2, p1, p2, k3], OpenCV's model and order (unitless, on "
                                "normalised coordinates); labels, depth and RGB are made through it; null or all "
                                "zeros = a pinhole"))

    @field_validator("distortion", mode="after")
    @classmethod
    def _zero_is_pinhole(cls, v: list[float] | None) -> list[float] | None:
        return None if v is not None and not any(v) else v  # all zeros: the pinhole, exactly

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        data = handler(self)
        if data.get("distortion", 0) is None:  # a pinhole's config (and its run's identity) are unchanged
            del data["distortion"]
        return data
    sensor: SensorConfig = Field(SensorConfig(), description="the RGB camera: exposure, blur, noise, white balance, "
                                                             "vignetting, gamma (see camera.sensor)")
    haze: HazeConfig = Field(HazeConfig(), description="dust haze in front of the RGB camera (see camera.haze)")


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
    rock: RockConfig = Field(RockConfig(), description="rock with shape: displaced walls, roof and floor (see "
                                                       "tunnel.rock); off by default")


# ---------------------------------------------------------------- walk
WALKWAY_HALF_WIDTH_M = 0.35  # trajectory.walkway_half_width_m's default (the head sway is added to it)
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
    walkway_half_width_m: float = Field(
        WALKWAY_HALF_WIDTH_M, ge=0, le=20, description="the walkway kept clear of equipment and of clutter that "
        "stands (rails and grates may lie in it): metres either side of the walk's line (lateral_offset), to which "
        "step.bob_lateral_m is added (±0.365 m at the defaults); it reaches eye_height + step.bob_vertical_m + "
        "0.25 m above the floor")
    step: StepConfig = Field(StepConfig(), description="step frequency and head bob (see trajectory.step)")
    head: HeadConfig = Field(HeadConfig(), description="random head turning (see trajectory.head)")

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        data = handler(self)
        if data.get("walkway_half_width_m") == WALKWAY_HALF_WIDTH_M:  # the default: the run's identity is unchanged
            del data["walkway_half_width_m"]
        return data


class LightingConfig(_Strict):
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


# outputs left out of the resolved config at their defaults, so that a run without them keeps its identity
OUTPUT_DEFAULTS_LEFT_OUT = MappingProxyType({"amodal": False, "flow": False, "flow_format": "kitti", "bop": False})


class OutputsConfig(_Strict):
    """Which files a run writes."""

    rgb: bool = Field(False, description="write RGB frames, made by render.engine (true/false)")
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
    png_compression: int = Field(1, ge=0, le=3, description="PNG deflate effort: 0 stored uncompressed (fastest, "
                                                            "largest), 1 libdeflate's fastest level, 2 its level 6, "
                                                            "3 its level 9 (smallest); pixels are lossless at every "
                                                            "level")
    jpeg_quality: int = Field(0, ge=0, le=100, description="0 = RGB frames as PNG; 1–100 = as JPEG files (.jpg) "
                                                           "of this quality (nothing to do with outputs.rgb off)")
    amodal: bool = Field(False, description="amodal masks and visibility: COCO annotations gain "
                                            "amodal_segmentation, amodal_bbox, amodal_area and visible_fraction, and "
                                            "instances.json lists the hidden ones apart (needs outputs.coco)")
    bop: bool = Field(False, description="the scene in BOP's format under bop/<scene>/: models, 6D poses and 3D "
                                         "boxes of every labelled instance, masks (needs outputs.coco and "
                                         "outputs.amodal, a pinhole camera)")
    flow: bool = Field(False, description="forward optical flow from each frame to the next, at grid resolution, "
                                          "with its valid mask (true/false)")
    flow_format: Literal["kitti", "flo"] = Field("kitti", description="flow files: kitti = KITTI's 16-bit PNG (u, v "
                                                                      "· 64 + 2^15, valid), flo = Middlebury .flo")

    @field_validator("amodal")
    @classmethod
    def _amodal_needs_coco(cls, v: bool, info: ValidationInfo) -> bool:
        if v and not info.data.get("coco", True):  # coco is validated before amodal
            raise ValueError("the amodal masks go into the COCO annotations: turn on outputs.coco")
        return v

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        data = handler(self)
        for key, default in OUTPUT_DEFAULTS_LEFT_OUT.items():  # at their defaults: the run's identity is unchanged
            if data.get(key) == default:
                del data[key]
        return data


class Config(_Strict):
    """A whole trajectory YAML: one scene description and one walk."""

    version: int = Field(description=f"file format version; this mine_o3d reads {SUPPORTED_VERSION}")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of every random draw (scene, walk, looks), integer ≥ 0")
    variations: int = Field(1, ge=1, le=100000, description="scene variations drawn from this description (count)")
    camera: CameraConfig = Field(CameraConfig(), description="image size and camera (see camera)")
    tunnel: TunnelConfig = Field(description="centreline and cross-section (see tunnel)")
    builtin_classes: Literal["all", "none"] | list[BuiltinThing] = Field(
        "all", description="which built-in equipment classes the dataset lists (all, none, or a list of names); "
                           "their category ids stay 1–6 either way and floor, wall and roof are always listed")
    catalogues: list[str] = Field([], max_length=32, description="asset catalogue files relative to this file's "
                                                                 "folder, besides assets/catalogue.yaml")
    classes: list[ClassEntry] = Field([], max_length=200, description="classes this trajectory adds (see classes[i])")
    objects: list[ObjectConfig] = Field([], description="equipment entries, each with a class (see objects[i] by "
                                                        "class)")
    clutter: list[ClutterEntry] = Field([], max_length=100, description="unlabelled clutter entries (see "
                                                                        "clutter[i])")
    trajectory: TrajectoryConfig = Field(TrajectoryConfig(), description="the walk (see trajectory)")
    lighting: LightingConfig = Field(LightingConfig(), description="RGB lighting ranges (see lighting)")
    randomise: RandomiseConfig = Field(RandomiseConfig(), description="domain randomisation of the RGB look (see "
                                                                      "randomise); off by default")
    outputs: OutputsConfig = Field(OutputsConfig(), description="which files a run writes (see outputs)")
    lidar: LidarConfig | None = Field(None, description="a spinning LiDAR on the head (see lidar); absent or null = "
                                                        "none, nothing cast")
    render: RenderConfig = Field(RenderConfig(), description="the RGB engine (see render)")
    imu: ImuConfig | None = Field(None, description="an IMU on the head (see imu); absent or null = none, nothing "
                                                    "simulated")

    @field_validator("builtin_classes", mode="before")
    @classmethod
    def _builtin_names(cls, v: Any) -> Any:
        names = get_args(BuiltinThing)
        if v in ("all", "none") if isinstance(v, str) else isinstance(v, list) and all(n in names for n in v):
            return v
        raise ValueError(f"use all, none or a list of built-in classes ({', '.join(names)}); got {quote(v)}")

    _library: Any = PrivateAttr(None)  # the loaded assets (mine_o3d.library.AssetLibrary), set by parse_config

    @property
    def library(self):
        """The assets the entries use, loaded when the config was parsed."""
        return self._library

    @property
    def filament(self) -> bool:
        """Whether RGB frames are drawn by Open3D's offscreen renderer (one per process, EGL and Mesa)."""
        return self.outputs.rgb and self.render.engine == "filament"

    @property
    def grid(self) -> tuple[int, int]:
        """(columns, rows) of the ray grid."""
        g = self.camera.grid
        return (self.camera.width, self.camera.height) if g is None else (g[0], g[1])
