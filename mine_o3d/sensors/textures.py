"""Textures of the ray-shaded renderer (mine_o3d/sensors/raytrace.py): every look's albedo in linear
light as a mip pyramid, all of them in one flat buffer that the shading kernels sample with wrap-around
(mine_o3d/sensors/shading.py), and the seeded fine relief of the tunnel surfaces.

The relief is what a helmet lamp shows on a rock drive and a smooth noise texture does not: centimetre
bumps, fractures (narrow grooves, dark inside) and grain. It is a height field in metres over a tile of
``RELIEF_TILE_M`` metres, stored as three channels the kernels sample like an albedo: an albedo factor and
the height's slope along the tile's two axes (metres per metre), which tilts the shading normal.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from ..core.jit import thread_map
from ..scene.materials import fractal_noise

DFG_SIZE = 32  # cells of the specular lobe's table along roughness and along n·v
DFG_SAMPLES = 2048  # half vectors per cell
RELIEF_SIZE = 512  # texels along a relief tile's side
RELIEF_TILE_M = 2.0  # metres a relief tile covers: 3.9 mm texels, repeating every 2 m


def srgb_table() -> np.ndarray:
    """(256,) float32: 8-bit sRGB code → linear light (IEC 61966-2-1), as the GPU decodes an sRGB texture."""
    c = np.arange(256, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


@dataclass(frozen=True)
class TextureSet:
    """Mip pyramids of 3-channel float32 textures in one buffer.

    data : (n, 3) texels (float32, or uint8 sRGB codes), level after level, texture after texture, rows
        top to bottom
    offset, width, height : (textures, MAX_LEVELS) int64 first texel, size of each level (0 past the last)
    levels : (textures,) int64 levels of each texture (level 0 = the image itself, the last 1×1)
    """

    data: np.ndarray
    offset: np.ndarray
    width: np.ndarray
    height: np.ndarray
    levels: np.ndarray


MAX_LEVELS = 16  # levels of a MAX_SIDE texture
MAX_SIDE = 1 << (MAX_LEVELS - 1)


def pyramid(image: np.ndarray) -> list[np.ndarray]:
    """Mip levels of (h, w, 3) float32 ``image``: each the one before it averaged down by two (area
    averaging; odd sizes round down), to 1×1."""
    levels = [np.ascontiguousarray(image, dtype=np.float32)]
    while levels[-1].shape[0] > 1 or levels[-1].shape[1] > 1:
        h, w = levels[-1].shape[:2]
        levels.append(cv2.resize(levels[-1], (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA))
    return levels


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """uint8 sRGB codes of float linear light in [0, 1] (the nearest code, through a 4096-step table)."""
    steps = np.linspace(0.0, 1.0, 4096)
    codes = np.where(steps <= 0.0031308, steps * 12.92, 1.055 * steps ** (1 / 2.4) - 0.055)
    table = np.clip(np.rint(codes * 255.0), 0, 255).astype(np.uint8)
    return table[np.clip(np.rint(linear * 4095.0), 0, 4095).astype(np.int32)]


def texture_set(images: list[np.ndarray], srgb: bool = False) -> TextureSet:
    """One TextureSet of (h, w, 3) float32 ``images`` (at least one; power-of-two sides). ``srgb``: the
    images are linear light in [0, 1], filtered down in linear light and stored as 8-bit sRGB codes (what
    a GPU's sRGB textures hold: a quarter of the memory; the kernels decode each texel they read)."""
    n = len(images)
    for t, img in enumerate(images):
        if any(side & (side - 1) for side in img.shape[:2]):
            raise ValueError(f"texture {t} is {img.shape[1]}×{img.shape[0]}: the sides must be powers of two")

    def levels_of(img: np.ndarray) -> list[tuple]:  # each texture's pyramid on its own: in threads
        return [(lv.shape[0], lv.shape[1], srgb_encode(lv.reshape(-1, 3)) if srgb else lv.reshape(-1, 3))
                for lv in pyramid(img)[:MAX_LEVELS]]

    offset, width, height = (np.zeros((n, MAX_LEVELS), np.int64) for _ in range(3))
    levels, parts, at = np.zeros(n, np.int64), [], 0
    for t, pyr in enumerate(thread_map(levels_of, images)):
        for k, (h, w, lv) in enumerate(pyr):
            offset[t, k], height[t, k], width[t, k] = at, h, w
            parts.append(lv)
            at += h * w
            levels[t] = k + 1
    return TextureSet(np.ascontiguousarray(np.concatenate(parts)), offset, width, height, levels)


@functools.lru_cache(maxsize=1)
def dfg_table(size: int = DFG_SIZE, samples: int = DFG_SAMPLES) -> np.ndarray:
    """(size, size, 2) float32 (A, B): the share E = F0 · A + B of light that is the same from every side
    which the GGX lobe reflects (the split-sum terms of Karis 2013, "Real Shading in Unreal Engine 4", which
    Filament bakes for its image-based light), at perceptual roughness j / (size − 1) (row j; α = max(
    roughness², 0.002), as the kernels clamp it) and n·v = (i / (size − 1))² (column i, at least 1e-4: the
    columns closer together towards grazing, where the terms change fastest; look up at √(n·v)). A
    Hammersley set of GGX half vectors, Filament's Smith-GGX correlated visibility and Schlick's Fresnel
    weight (1 − v·h)⁵: A = mean((1 − Fc) · Gv), B = mean(Fc · Gv), Gv = 4 V n·l v·h / n·h."""
    k = np.arange(samples)
    bits = k.astype(np.uint32)
    rev = np.zeros(samples, np.float64)
    for b in range(32):  # the radical inverse in base 2
        rev += ((bits >> b) & 1) * 2.0 ** -(b + 1)
    xi, phi = (k + 0.5) / samples, 2.0 * np.pi * rev
    grid = np.linspace(0.0, 1.0, size)
    nov = np.maximum(grid * grid, 1e-4)[None, :]  # (1, size): every n·v at once, denser towards grazing
    v = np.stack([np.sqrt(1.0 - nov[0] ** 2), np.zeros(size), nov[0]], -1)  # (size, 3)
    out = np.zeros((size, size, 2), np.float64)
    for j, rough in enumerate(grid):
        a2 = max(rough * rough, 0.002) ** 2
        cos_h = np.sqrt((1.0 - xi) / (1.0 + (a2 - 1.0) * xi))
        sin_h = np.sqrt(1.0 - cos_h * cos_h)
        h = np.stack([sin_h * np.cos(phi), sin_h * np.sin(phi), cos_h], -1)  # (samples, 3)
        voh = h @ v.T  # (samples, size)
        noh = cos_h[:, None]
        nol = 2.0 * voh * noh - nov
        ok = (nol > 0.0) & (voh > 0.0)
        nol, voh = np.where(ok, nol, 1.0), np.where(ok, voh, 0.0)
        vis = 0.5 / (nol * np.sqrt(nov * nov * (1.0 - a2) + a2) + nov * np.sqrt(nol * nol * (1.0 - a2) + a2))
        gv = np.where(ok, 4.0 * vis * nol * voh / noh, 0.0)
        fc = (1.0 - voh) ** 5
        out[j, :, 0], out[j, :, 1] = ((1.0 - fc) * gv).sum(0) / samples, (fc * gv).sum(0) / samples
    return out.astype(np.float32)


def power_of_two(n: int) -> int:
    """The power of two nearest ``n`` (≥ 1) on a log scale, at most MAX_SIDE."""
    return int(min(2 ** round(np.log2(max(n, 1))), MAX_SIDE))


def linear_albedo(albedo: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(h', w', 3) float32 linear light of an (h, w, 3) (or (h, w)) uint8 sRGB albedo image, resampled (in
    linear light) to the nearest power-of-two sides, as mip-mapping samplers have long wanted them: the
    kernels then wrap coordinates with a mask."""
    a = np.asarray(albedo, np.uint8)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    lin = table[a[..., :3]]
    h, w = power_of_two(lin.shape[0]), power_of_two(lin.shape[1])
    if (h, w) == lin.shape[:2]:
        return lin
    shrink = h < lin.shape[0] or w < lin.shape[1]
    return cv2.resize(lin, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def _wrap_blur(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a tile that wraps around (padded with its own opposite edges)."""
    pad = int(np.ceil(4 * sigma))
    big = cv2.GaussianBlur(np.pad(a, pad, mode="wrap"), (0, 0), sigma)
    return big[pad:-pad, pad:-pad]


def _fractures(rng: np.random.Generator, size: int, width: float) -> np.ndarray:
    """(size, size) float32 in [0, 1]: 1 inside a fracture. Fractures are the ridges of value noise (where it
    crosses its median), a few texels wide: a connected network of thin lines that tiles."""
    n = fractal_noise(rng, size, octaves=4)
    ridge = np.abs(n - np.median(n))
    return np.clip(1.0 - ridge / width, 0.0, 1.0) ** 2


def relief(rng: np.random.Generator, surface: str, size: int = RELIEF_SIZE) -> np.ndarray:
    """(size, size, 3) float32 relief tile of a tunnel surface (``"wall"``, ``"roof"`` or ``"floor"``):
    albedo factor, slope along the tile's columns and along its rows (metres per metre)."""
    texel = RELIEF_TILE_M / size
    bumps = fractal_noise(rng, size, octaves=5) - 0.5  # centimetre-scale lumps
    grain = _wrap_blur(rng.random((size, size)).astype(np.float32), 0.8) - 0.5
    grain /= max(float(np.abs(grain).max()), 1e-6)
    if surface == "floor":  # mud and gravel: lumps and grit, no fractures
        cracks = np.zeros((size, size), np.float32)
        height = 0.02 * bumps + 0.0025 * grain
    else:
        cracks = np.maximum(_fractures(rng, size, 0.022), 0.6 * _fractures(rng, size, 0.012))
        height = 0.045 * bumps + 0.0015 * grain - 0.008 * _wrap_blur(cracks, 1.5)
    factor = (1.0 - 0.6 * cracks) * (1.0 + 0.18 * grain) * (1.0 + 0.35 * bumps)
    factor /= float(factor.mean())  # seen from afar (the last mip levels) the relief changes nothing
    slope_u = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) / (2 * texel)
    slope_v = (np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0)) / (2 * texel)
    return np.stack([np.clip(factor, 0.05, 2.0), slope_u, slope_v], axis=-1).astype(np.float32)
