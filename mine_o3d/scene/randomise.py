"""Domain randomisation of the looks (``randomise``) and the looks of the
rock's shotcrete sections (``tunnel.rock.shotcrete``).

Both change Looks already drawn by :func:`mine_o3d.scene.materials.scene_looks`
and draw from streams of their own, so a config without them draws exactly
what it drew before:

* ``(variation, STREAM_RANDOMISE, 0, id)``: one object's paint, rust and dirt;
* ``(variation, STREAM_RANDOMISE, 1)``: the variation's wetness, rock and floor
  tone; ``(variation, STREAM_RANDOMISE, 3)``: its lights (mine_o3d.scene.lighting);
* ``(variation, STREAM_RANDOMISE, 2, frame)``: the cap lamp in one frame;
* ``(variation, STREAM_ROCK, 2, id)``: the bare-rock and shotcrete looks of a
  wall or roof with shotcrete sections.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from ..core.geometry import readonly
from ..core.jit import thread_map
from ..core.seeds import STREAM_RANDOMISE, STREAM_ROCK, rng_for
from .materials import STUFF, Look, fractal_noise, rock_look, shotcrete_look

RUST_RGB = readonly(np.array([0.35, 0.16, 0.06], np.float32))
MUD_RGB = readonly(np.array([0.22, 0.18, 0.13], np.float32))
WET_DARKENING = 0.35  # a fully wet surface reflects this much less light (albedo × (1 − 0.35·wetness))
WET_SMOOTHING = 0.6  # … and is this much less rough (roughness × (1 − 0.6·wetness))


def _u(rng: np.random.Generator, r) -> float:
    return float(rng.uniform(r[0], r[1]))


def shift_hsv(rgb: np.ndarray, hue_deg: float = 0.0, saturation: float = 1.0, value: float = 1.0) -> np.ndarray:
    """(h, w, 3) uint8 RGB with its hue turned by ``hue_deg`` and saturation and value scaled (clipped)."""
    hsv = cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2HSV)  # H in [0, 360), S and V in [0, 1]
    hsv[..., 0] = np.mod(hsv[..., 0] + hue_deg, 360.0)
    hsv[..., 1] = np.clip(hsv[..., 1] * saturation, 0.0, 1.0)
    hsv[..., 2] = np.clip(hsv[..., 2] * value, 0.0, 1.0)
    return (np.clip(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _wet(look: Look, wetness: float) -> Look:
    if not wetness:
        return look
    alb = (look.albedo.astype(np.float32) * (1.0 - WET_DARKENING * wetness) + 0.5).astype(np.uint8)
    return replace(look, albedo=alb, roughness=max(0.05, look.roughness * (1.0 - WET_SMOOTHING * wetness)))


def _weathered(rng: np.random.Generator, albedo: np.ndarray, rust: float, dirt: float) -> np.ndarray:
    """Rust patches (where a noise texture exceeds 1 − rust) and a mud film (dirt × a noise texture)."""
    rgb = albedo.astype(np.float32) / 255.0
    n1, n2 = fractal_noise(rng), fractal_noise(rng)
    if rgb.shape[:2] not in (n1.shape, (1, 1)):  # an asset file's texture of its own size
        n1, n2 = (cv2.resize(n, rgb.shape[1::-1], interpolation=cv2.INTER_LINEAR) for n in (n1, n2))
    if rust:
        cover = np.clip((n1 - (1.0 - rust)) * 4.0, 0.0, 1.0)[..., None]
        rgb = rgb * (1.0 - cover) + RUST_RGB * cover * (0.6 + 0.4 * n2[..., None])
    if dirt:
        film = (dirt * (0.4 + 0.6 * n2))[..., None]
        rgb = rgb * (1.0 - film) + MUD_RGB * film
    return (np.clip(rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _thing(rnd, seed: int, variation: int, obj_id: int, look: Look, wetness: float) -> Look:
    rng = rng_for(seed, variation, STREAM_RANDOMISE, 0, obj_id)
    hue = float(rng.uniform(-rnd.paint_hue_deg, rnd.paint_hue_deg))
    sat, val, rust, dirt = _u(rng, rnd.paint_saturation), _u(rng, rnd.paint_value), _u(rng, rnd.rust), _u(rng, rnd.dirt)

    def repainted(one: Look) -> Look:
        albedo = shift_hsv(one.albedo, hue, sat, val)
        if rust or dirt:
            albedo = _weathered(rng, albedo, rust, dirt)
        return _wet(replace(one, albedo=albedo), wetness)

    if not look.materials:
        return repainted(look)
    each = tuple(repainted(m) for m in look.materials)  # an asset file's materials: every one repainted alike
    return replace(each[0], materials=each, material_triangles=look.material_triangles)


def _stuff(look: Look, name: str, hue: float, rock_value: float, floor_value: float, wetness: float) -> Look:
    if name == "floor":
        out = replace(look, albedo=shift_hsv(look.albedo, hue, 1.0, floor_value))
    else:
        out = replace(look, albedo=shift_hsv(look.albedo, hue, 1.0, rock_value))
        if look.alternate is not None:
            out = replace(out, alternate=_stuff(look.alternate, name, hue, rock_value, floor_value, 0.0))
    wet = _wet(out, wetness)
    if wet.alternate is not None:
        wet = replace(wet, alternate=_wet(wet.alternate, wetness))
    return wet


def randomise_looks(cfg, scene, variation: int, looks: dict[int, Look]) -> dict[int, Look]:
    """``looks`` with cfg.randomise's paint, rust, dirt, wetness and rock and floor tone drawn for variation
    ``variation`` (the same dict back when randomise changes no look)."""
    rnd = cfg.randomise
    if not rnd.looks_active:
        return looks
    rng = rng_for(cfg.seed, variation, STREAM_RANDOMISE, 1)
    wetness, hue = _u(rng, rnd.wetness), float(rng.uniform(-rnd.rock_hue_deg, rnd.rock_hue_deg))
    rock_value, floor_value = _u(rng, rnd.rock_value), _u(rng, rnd.floor_value)

    def one(o) -> Look:  # each object from its own stream (a thing's) or the variation's draws: in threads
        if o.class_name in STUFF:
            return _stuff(looks[o.id], o.class_name, hue, rock_value, floor_value, wetness)
        return _thing(rnd, cfg.seed, variation, o.id, looks[o.id], wetness)

    return dict(zip((o.id for o in scene.objects), thread_map(one, scene.objects)))


def section_looks(cfg, scene, variation: int, looks: dict[int, Look]) -> dict[int, Look]:
    """``looks`` where a wall or roof with shotcrete sections (attributes["shotcrete"]: per triangle) gets bare
    rock with shotcrete as its alternate look on those triangles."""
    out = dict(looks)
    for o in scene.objects:
        flags = o.attributes.get("shotcrete") if o.class_name in STUFF else None
        if flags is None:
            continue
        rng = rng_for(cfg.seed, variation, STREAM_ROCK, 2, o.id)
        rock = rock_look(fractal_noise(rng), float(rng.uniform(0.8, 1.1)))
        shot = shotcrete_look(rng, fractal_noise(rng), float(rng.uniform(0.8, 1.1)))
        out[o.id] = replace(rock, alternate=shot, alternate_triangles=np.asarray(flags, bool))
    return out


def exposure_offset(cfg, variation: int, frame: int) -> float:
    """Frame ``frame``'s exposure offset in stops (0.0 when randomise.exposure_ev is [0, 0]), from the
    frame's own stream ``(variation, STREAM_RANDOMISE, 4, frame)``: any worker, any order, the same."""
    r = cfg.randomise.exposure_ev
    if r == [0.0, 0.0]:
        return 0.0
    return float(rng_for(cfg.seed, variation, STREAM_RANDOMISE, 4, frame).uniform(r[0], r[1]))


def cap_lamp_scale(cfg, variation: int, frame: int) -> float:
    """The cap lamp's intensity multiplier in frame ``frame`` (1.0 when randomise.cap_lamp_flicker is [1, 1])."""
    r = cfg.randomise.cap_lamp_flicker
    if r == [1.0, 1.0]:
        return 1.0
    return float(rng_for(cfg.seed, variation, STREAM_RANDOMISE, 2, frame).uniform(r[0], r[1]))
