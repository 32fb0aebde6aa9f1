"""Procedural looks: seeded noise textures for rock, shotcrete and mud, and
painted or rusted metal per equipment class. Renderer-agnostic: a Look is an
albedo image plus PBR scalars; mine_o3d.sensors.render turns it into Open3D materials.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

TEXTURE_SIZE = 256

STUFF = frozenset({"floor", "wall", "roof"})  # the tunnel surfaces (their own looks)


@dataclass(frozen=True)
class Look:
    albedo: np.ndarray  # (h, w, 3) uint8 sRGB: TEXTURE_SIZE² when drawn here, an asset file's texture, or 1×1
    roughness: float
    metallic: float
    # a second look for some of the object's triangles (shotcrete sections of the rock): (m,) bool per triangle
    alternate: Look | None = None
    alternate_triangles: np.ndarray | None = None
    # an asset file's materials, one look each (this look is the first), and each triangle's index into them
    materials: tuple[Look, ...] = ()
    material_triangles: np.ndarray | None = None

    def layers(self) -> list[tuple[Look, np.ndarray | None]]:
        """(look, (m,) bool mask of the triangles it covers, None = all) of each look the object is drawn in."""
        if self.alternate is not None:
            alt = np.asarray(self.alternate_triangles, bool)
            return [(self, ~alt), (self.alternate, alt)]
        if len(self.materials) > 1:
            idx = np.asarray(self.material_triangles)
            return [(m, idx == j) for j, m in enumerate(self.materials)]
        return [(self, None)]


def fractal_noise(rng: np.random.Generator, size: int = TEXTURE_SIZE, octaves: int = 5) -> np.ndarray:
    """Tileable-enough value noise in [0, 1], (size, size) float32."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for k in range(octaves):
        cells = 4 * 2**k
        grid = rng.random((cells, cells)).astype(np.float32)
        grid = np.pad(grid, 1, mode="wrap")
        up = cv2.resize(grid, (size + 2 * size // cells, size + 2 * size // cells), interpolation=cv2.INTER_CUBIC)
        o = size // cells
        out += amp * up[o : o + size, o : o + size]
        total += amp
        amp *= 0.55
    out /= total
    return np.clip((out - out.min()) / max(float(np.ptp(out)), 1e-6), 0, 1)


def _tint(noise: np.ndarray, dark, light) -> np.ndarray:
    dark, light = np.asarray(dark, np.float32), np.asarray(light, np.float32)
    rgb = dark + noise[..., None] * (light - dark)
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def stuff_look(rng: np.random.Generator, name: str) -> Look:
    n = fractal_noise(rng)
    if name == "floor":  # wet mud and gravel
        grit = (rng.random(n.shape) > 0.97).astype(np.float32) * 0.3
        return Look(_tint(np.clip(n + grit, 0, 1), (0.10, 0.08, 0.06), (0.38, 0.31, 0.24)), 0.9, 0.0)
    shade = rng.uniform(0.8, 1.1)
    if rng.random() < 0.5:
        return shotcrete_look(rng, n, shade)
    return rock_look(n, shade)


def shotcrete_look(rng: np.random.Generator, n: np.ndarray, shade: float) -> Look:
    """Shotcrete: light grey, fine (n: a fractal_noise texture; shade: brightness, ~0.8–1.1)."""
    fine = fractal_noise(rng, octaves=2) * 0.25
    light = (0.62 * shade, 0.60 * shade, 0.57 * shade)
    return Look(_tint(np.clip(0.6 * n + fine, 0, 1), (0.30 * shade,) * 3, light), 0.95, 0.0)


def rock_look(n: np.ndarray, shade: float) -> Look:
    """Bare rock: darker, brown-grey, strong contrast (n: a fractal_noise texture; shade: brightness)."""
    return Look(_tint(n**1.4, (0.08, 0.07, 0.06), (0.45 * shade, 0.40 * shade, 0.34 * shade)), 0.85, 0.0)


def thing_look(rng: np.random.Generator, paints) -> Look:
    """Painted metal in one of ``paints`` (the class's, from its registry entry), with grime and rust."""
    base = np.asarray(paints[int(rng.integers(len(paints)))], np.float32)
    n = fractal_noise(rng)
    rust_amount = rng.uniform(0.0, 0.5)
    rust = np.clip((fractal_noise(rng) - (1 - rust_amount)) * 4, 0, 1)[..., None]
    grime = 0.75 + 0.25 * n[..., None]
    rgb = base * grime * (1 - rust) + np.array([0.35, 0.16, 0.06], np.float32) * rust * (0.6 + 0.4 * n[..., None])
    roughness, metallic = float(rng.uniform(0.35, 0.7)), float(rng.uniform(0.1, 0.5))
    return Look((np.clip(rgb, 0, 1) * 255).astype(np.uint8), roughness, metallic)


def scene_looks(rng: np.random.Generator, scene) -> dict[int, Look]:
    """A look per object of ``scene`` (instance id → Look): the tunnel surfaces
    and every piece of equipment get their own texture draw; an asset file's
    own materials are its look."""
    return {o.id: _look(rng, scene, o) for o in scene.objects}


def _look(rng: np.random.Generator, scene, o) -> Look:
    if o.texture is not None:
        return file_look(o.texture)
    if o.class_name in STUFF:
        return stuff_look(rng, o.class_name)
    return thing_look(rng, scene.classes.by_name[o.class_name].paints)


def file_look(surface) -> Look:
    """The look of an asset file's own materials (a mine_o3d.library.surface.Surface): one material, or
    the first with every material and each triangle's among them."""
    looks = tuple(Look(p.albedo, p.roughness, p.metallic) for p in surface.paints)
    if len(looks) == 1:
        return looks[0]
    return Look(looks[0].albedo, looks[0].roughness, looks[0].metallic, materials=looks,
                material_triangles=np.asarray(surface.triangle_paint))
