"""Lighting plans: where the tunnel lamps hang, how bright and how warm they
are, the cap lamp and the ambient light of one scene variation.

Part of the scene description, renderer-agnostic (no Open3D): a plan is drawn
from the Scene, the lighting config and a seeded stream, and a backend
(mine_o3d.sensors.render) only draws what it is given. Intensities are in Filament's
physical units, which the config states.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.seeds import STREAM_LOOKS, STREAM_RANDOMISE, rng_for
from .materials import Look, scene_looks
from .randomise import randomise_looks, section_looks

CAP_LAMP_KELVIN = 5500.0  # the cap lamp: a spot along the optical axis, full inside the inner cone, none outside
CAP_LAMP_INNER_DEG = 12.0
CAP_LAMP_OUTER_DEG = 35.0
LAMP_CLEARANCE_M = 0.3  # a tunnel lamp hangs at least this far from any equipment's collider
LAMP_SHIFT_M = 0.35  # … moved up or down its wall in steps of this much until it does


@dataclass(frozen=True)
class Light:
    kind: str  # "point" (tunnel lamp); the cap lamp is implicit
    position: np.ndarray  # world, metres
    color: tuple[float, float, float]
    intensity: float
    station: float = 0.0  # metres along the centreline, for culling


@dataclass(frozen=True)
class Lighting:
    cap_lamp_intensity: float
    cap_lamp_color: tuple[float, float, float]
    ambient: float  # indirect light intensity
    lamps: tuple[Light, ...]
    unlit: bool = False  # flat light: every surface shows its albedo, no lamp, no shading (FLAT_LIGHT)

    def lamps_between(self, lo: float, hi: float) -> list[Light]:
        """The tunnel lamps at stations lo … hi (metres, inclusive): those lit
        when only that stretch of the tunnel is drawn."""
        return [lamp for lamp in self.lamps if lo <= lamp.station <= hi]


def kelvin_to_rgb(k: float) -> tuple[float, float, float]:
    """Approximate colour of a black body at ``k`` kelvin (Tanner Helland's fit), 0-1."""
    t = k / 100.0
    if t <= 66:
        r = 1.0
        g = np.clip((99.4708025861 * np.log(t) - 161.1195681661) / 255, 0, 1)
    else:
        r = np.clip(329.698727446 * (t - 60) ** -0.1332047592 / 255, 0, 1)
        g = np.clip(288.1221695283 * (t - 60) ** -0.0755148492 / 255, 0, 1)
    if t >= 66:
        b = 1.0
    else:
        b = 0.0 if t <= 19 else np.clip((138.5177312231 * np.log(t - 10) - 305.0447927307) / 255, 0, 1)
    return float(r), float(g), float(b)


def collider_boxes(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centres (k, 3), axes (k, 3, 3), half sizes (k, 3)) of every collider of the scene's objects."""
    boxes = [c for o in scene.objects for c in o.colliders]
    if not boxes:
        return np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3))
    return (np.array([c.center for c in boxes]), np.array([c.axes for c in boxes]), np.array([c.half for c in boxes]))


def box_distance(p: np.ndarray, boxes) -> float:
    """Distance (metres) from point ``p`` to the nearest of ``boxes`` (:func:`collider_boxes`); inf for none."""
    centre, axes, half = boxes
    if not len(centre):
        return float("inf")
    local = np.einsum("kij,ki->kj", axes, p - centre)  # the point in each box's axes
    return float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1).min())


def wall_point(scene, station: float, side: float, z: float) -> np.ndarray:
    """The point 0.15 m off the design wall on ``side`` (±1) at height ``z`` above the floor at ``station``."""
    p, _, n, b = (a[0] for a in scene.samples.frame_at(np.array([station])))
    y = float(scene.profile.half_width(np.array(z))) - 0.15
    return p + side * y * n + z * b


def clear_height(scene, boxes, station: float, side: float, z: float) -> float:
    """``z``, or the nearest height in steps of LAMP_SHIFT_M up or down the wall (0.2 m clear of floor and
    crown) where a lamp is LAMP_CLEARANCE_M clear of every collider; ``z`` if none is."""
    top = scene.profile.height - 0.2
    for k in range(8):
        for dz in ((0.0,) if k == 0 else (-k * LAMP_SHIFT_M, k * LAMP_SHIFT_M)):
            h = z + dz
            if 0.2 <= h <= top and box_distance(wall_point(scene, station, side, h), boxes) >= LAMP_CLEARANCE_M:
                return h
    return z


def plan_lighting(cfg, scene, rng: np.random.Generator) -> Lighting:
    """Cap lamp, sparse wall lamps at random spacing, intensity and colour
    temperature, low ambient; some variations dim. cfg: config.LightingConfig;
    scene: types.Scene (its centreline samples and profile place the lamps)."""
    dim = cfg.dim_factor if rng.random() < cfg.dim_probability else 1.0
    samples, profile = scene.samples, scene.profile
    lamps, boxes = [], collider_boxes(scene)
    s = float(rng.uniform(2.0, cfg.lamp_spacing_m[1]))
    side = 1 if rng.random() < 0.5 else -1
    while s < samples.length - 1.0:
        z = clear_height(scene, boxes, s, side, 0.85 * profile.wall_height)  # off the equipment on that wall
        lamps.append(Light("point", wall_point(scene, s, side, z), kelvin_to_rgb(rng.uniform(*cfg.lamp_kelvin)),
                           dim * float(rng.uniform(*cfg.lamp_intensity)), s))
        s += float(rng.uniform(*cfg.lamp_spacing_m))
        side = -side
    return Lighting(
        cap_lamp_intensity=dim * float(rng.uniform(*cfg.cap_lamp_intensity)),
        cap_lamp_color=kelvin_to_rgb(CAP_LAMP_KELVIN),
        ambient=dim * float(rng.uniform(*cfg.ambient)),
        lamps=tuple(lamps),
    )


# Flat light: no lamps, every material unlit, so that a pixel's colour is its surface's albedo texel (what
# a texture check compares against; never a dataset's look).
FLAT_LIGHT = Lighting(cap_lamp_intensity=0.0, cap_lamp_color=(1.0, 1.0, 1.0), ambient=0.0, lamps=(), unlit=True)


def randomise_lighting(cfg, scene, variation: int, lighting: Lighting) -> Lighting:
    """``lighting`` with cfg.randomise's cap lamp colour and lamp heights, drawn from the variation's stream
    ``(variation, STREAM_RANDOMISE, 3)``; unchanged when those ranges are degenerate."""
    rnd = cfg.randomise
    if not rnd.lights_active:
        return lighting
    rng = rng_for(cfg.seed, variation, STREAM_RANDOMISE, 3)
    cap = kelvin_to_rgb(float(rng.uniform(*rnd.cap_lamp_kelvin)))
    lamps, profile, boxes = [], scene.profile, collider_boxes(scene)
    for lamp in lighting.lamps:
        # the lamp moves up or down its wall (its side kept, 0.15 m off the wall, 0.2 m clear of floor and crown,
        # and off the equipment)
        _, y, z = scene.samples.to_local(lamp.position[None, :])[0]
        z = float(np.clip(z + rng.uniform(*rnd.lamp_height_m), 0.2, profile.height - 0.2))
        side = float(np.sign(y))
        lamps.append(replace(lamp, position=wall_point(scene, lamp.station, side,
                                                       clear_height(scene, boxes, lamp.station, side, z))))
    return replace(lighting, cap_lamp_color=cap, lamps=tuple(lamps))


def scene_appearance(cfg, scene, variation: int = 0) -> tuple[dict[int, Look], Lighting]:
    """Looks (per instance id) and lighting of scene variation ``variation``
    (cfg: a validated Config), both from the variation's one looks stream:
    the looks are drawn first, then the lighting; then the shotcrete sections'
    looks and cfg.randomise's changes, each from streams of their own."""
    rng = rng_for(cfg.seed, variation, STREAM_LOOKS)
    looks = scene_looks(rng, scene)
    lighting = plan_lighting(cfg.lighting, scene, rng)
    looks = randomise_looks(cfg, scene, variation, section_looks(cfg, scene, variation, looks))
    return looks, randomise_lighting(cfg, scene, variation, lighting)


CAP_LAMP_COLOR = kelvin_to_rgb(CAP_LAMP_KELVIN)
