"""Config models of the rock surface (``tunnel.rock``) and of the domain
randomisation (``randomise``). Every default leaves the scene as it is without
them: zero amplitudes, unit multipliers, zero jitter."""

from __future__ import annotations

from pydantic import Field

from .base import _Strict, bounded_range

_SECTION_RANGE = bounded_range(1.0, 1e6)
_FACTOR_RANGE = bounded_range(0.0, 4.0)
_SHARE_RANGE = bounded_range(0.0, 1.0)
_OFFSET_RANGE = bounded_range(-2.0, 2.0)
_KELVIN = bounded_range(1000.0, 40000.0)


class RockFloorConfig(_Strict):
    """The floor's shape: gentle unevenness, two wheel ruts and loose rock (all 0 = flat)."""

    amplitude_m: float = Field(0.0, ge=0, le=0.05, description="unevenness of the floor, metres: the noise term lies "
                                                               "within ± this")
    rut_depth_m: float = Field(0.0, ge=0, le=0.1, description="depth of the two wheel ruts, metres (0 = none)")
    rut_width_m: float = Field(0.5, gt=0.05, le=2.0, description="width of a rut, metres")
    rut_gauge_m: float = Field(1.8, ge=0.2, le=10.0, description="distance between the ruts' centres, metres")
    loose_rock_m: float = Field(0.0, ge=0, le=0.15, description="height of the largest loose stones above the floor, "
                                                                "metres (0 = none)")
    loose_rock_density: float = Field(0.3, ge=0, le=1, description="how much of the floor loose rock covers (0 none … "
                                                                   "1 most), unitless")


class ShotcreteConfig(_Strict):
    """Stretches of the walls and roof sprayed with shotcrete: smoother and lighter than bare rock."""

    share: float = Field(0.0, ge=0, le=1, description="chance (0–1) that a section of the tunnel is shotcreted")
    section_m: _SECTION_RANGE = Field([8.0, 30.0], description="length of a section along the tunnel, metres (≥ 1)")
    smoothing: float = Field(0.25, ge=0, le=1, description="rock amplitude kept under shotcrete (0 = smooth, 1 = as "
                                                           "bare rock)")


class RockConfig(_Strict):
    """Rock with shape: the tunnel surface displaced along its normals by seeded fractal noise (off while every
    amplitude, the overbreak and the shotcrete share are 0)."""

    amplitude_m: float = Field(0.0, ge=0, le=1.0, description="roughness of bare rock on the walls and roof, metres: "
                                                              "the noise term lies within ± this")
    overbreak_m: float = Field(0.0, ge=0, le=1.0, description="mean excavation beyond the design profile on the walls "
                                                              "and roof, metres; the walls and roof move outward only "
                                                              "(by 0 to overbreak_m + amplitude_m)")
    scale_m: float = Field(1.5, ge=0.05, le=50.0, description="size of the largest bumps (the noise's base "
                                                              "wavelength), metres")
    octaves: int = Field(3, ge=1, le=6, description="noise octaves, each half the size and amplitude of the last "
                                                    "(count)")
    spacing_m: float = Field(0.15, ge=0.02, le=1.0, description="vertex spacing of the displaced surface around the "
                                                                "profile and along the tunnel (at most "
                                                                "tunnel.sample_spacing), metres")
    floor: RockFloorConfig = Field(RockFloorConfig(), description="the floor's shape (see tunnel.rock.floor)")
    shotcrete: ShotcreteConfig = Field(ShotcreteConfig(), description="shotcrete sections (see "
                                                                      "tunnel.rock.shotcrete)")

    @property
    def active(self) -> bool:
        f = self.floor
        return bool(self.amplitude_m or self.overbreak_m or self.shotcrete.share or f.amplitude_m or f.rut_depth_m
                    or f.loose_rock_m)


class RandomiseConfig(_Strict):
    """Domain randomisation of the RGB look, drawn per scene variation (per object for paint, rust and dirt; per
    frame for the cap lamp). The defaults change nothing."""

    paint_hue_deg: float = Field(0.0, ge=0, le=180, description="equipment paint hue shift, ± degrees, per object")
    paint_saturation: _FACTOR_RANGE = Field([1.0, 1.0], description="equipment paint saturation multiplier range, "
                                                                    "per object")
    paint_value: _FACTOR_RANGE = Field([1.0, 1.0], description="equipment paint brightness multiplier range, per "
                                                               "object")
    rust: _SHARE_RANGE = Field([0.0, 0.0], description="extra rust cover of equipment (0–1) range, per object")
    dirt: _SHARE_RANGE = Field([0.0, 0.0], description="mud and dust film on equipment (0–1) range, per object")
    wetness: _SHARE_RANGE = Field([0.0, 0.0], description="wetness (0–1) range, per variation: darker albedo, lower "
                                                          "roughness of the rock, floor and equipment")
    rock_hue_deg: float = Field(0.0, ge=0, le=180, description="hue shift of the rock and shotcrete texture, ± "
                                                               "degrees, per variation")
    rock_value: _FACTOR_RANGE = Field([1.0, 1.0], description="rock and shotcrete brightness multiplier range, per "
                                                              "variation")
    floor_value: _FACTOR_RANGE = Field([1.0, 1.0], description="floor texture brightness multiplier range, per "
                                                               "variation")
    lamp_height_m: _OFFSET_RANGE = Field([0.0, 0.0], description="offset of each tunnel lamp from its mounting "
                                                                 "height, metres (−2 to 2), per lamp")
    cap_lamp_kelvin: _KELVIN = Field([5500.0, 5500.0], description="cap lamp colour temperature range, kelvin, per "
                                                                   "variation")
    cap_lamp_flicker: _FACTOR_RANGE = Field([1.0, 1.0], description="cap lamp intensity multiplier range, drawn per "
                                                                    "frame (battery, aim)")

    exposure_ev: _OFFSET_RANGE = Field([0.0, 0.0], description="exposure offset range, stops, drawn per frame "
                                                               "(auto-exposure hunting, a lamp's aim) and added to "
                                                               "camera.sensor.ev; applied by the RGB camera model")

    @property
    def active(self) -> bool:
        return self.looks_active or self.lights_active or self.per_frame

    @property
    def looks_active(self) -> bool:
        return bool(self.paint_hue_deg or self.rock_hue_deg or any(
            r != [1.0, 1.0] for r in (self.paint_saturation, self.paint_value, self.rock_value, self.floor_value))
                    or any(r != [0.0, 0.0] for r in (self.rust, self.dirt, self.wetness)))

    @property
    def lights_active(self) -> bool:
        return self.lamp_height_m != [0.0, 0.0] or self.cap_lamp_kelvin != [5500.0, 5500.0]

    @property
    def per_frame(self) -> bool:
        return self.cap_lamp_flicker != [1.0, 1.0]

    @property
    def exposure_varies(self) -> bool:
        return self.exposure_ev != [0.0, 0.0]
