"""Depth-sensor models: what a real RGB-D camera would report instead of the
raycaster's exact z-depth.

Two kinds of range noise:

- ``disparity`` (structured light, active stereo): the sensor measures the
  disparity ``d = f·b / z`` (``f`` focal length in pixels of the depth grid,
  ``b`` baseline) with Gaussian noise ``σ_d`` pixels and quantises it to
  ``q`` pixels, so the z-depth error grows with z²:
  ``σ_z(z) = z² / (f·b) · √(σ_d² + q²/12)`` (quantisation as uniform noise of
  variance q²/12, fair once σ_d ≳ q/2);
- ``tof`` (time of flight): Gaussian noise along the ray,
  ``σ_z(z) = σ_0 + k·z``.

and, for every kind, the returns a real sensor misses: outside
``[min_range_m, max_range_m]``; where the ray meets the surface at more than
``grazing_deg`` from its normal; on dark surfaces (grey level of the RGB below
``dark_level``, with probability ``dark_dropout``; only with RGB); at depth
edges (a jump over ``edge_jump`` × z, widened by ``edge_px``) dropped with
``edge_dropout`` or turned into flying pixels (depth between the two sides)
with ``flying``; and anywhere with ``dropout``. All draws come from the
generator passed in (seeded per frame by the caller).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from types import MappingProxyType

import cv2
import numpy as np
from numba import njit, prange

from ..core.jit import JIT


@dataclass(frozen=True)
class DepthSensor:
    """One depth sensor's parameters (metres, pixels, degrees, probabilities 0–1)."""

    name: str = "ideal"
    kind: str = "ideal"  # ideal | disparity | tof
    min_range_m: float = 0.0
    max_range_m: float = float("inf")
    baseline_m: float = 0.0
    disparity_std_px: float = 0.0
    disparity_step_px: float = 0.0
    range_std_m: float = 0.0
    range_std_per_m: float = 0.0
    grazing_deg: float = 90.0
    dark_level: float = 0.0
    dark_dropout: float = 0.0
    edge_jump: float = 0.05
    edge_px: int = 1
    edge_dropout: float = 0.0
    flying: float = 0.0
    dropout: float = 0.0

    def std_m(self, z: np.ndarray, focal_px: float) -> np.ndarray:
        """The model's z-depth noise std (metres) at z-depth ``z`` for a depth grid of focal length ``focal_px``."""
        z = np.asarray(z, dtype=np.float64)
        if self.kind == "disparity":
            return z**2 / (focal_px * self.baseline_m) * np.hypot(self.disparity_std_px,
                                                                  self.disparity_step_px / np.sqrt(12.0))
        if self.kind == "tof":
            return self.range_std_m + self.range_std_per_m * z
        return np.zeros_like(z)


PRESETS = MappingProxyType({
    "ideal": DepthSensor(),
    # in the spirit of a Kinect v1 / PrimeSense: 7.5 cm baseline, 1/8-pixel disparity steps
    "structured_light": DepthSensor("structured_light", "disparity", 0.5, 8.0, baseline_m=0.075,
                                    disparity_std_px=0.1, disparity_step_px=0.125, grazing_deg=75.0, dark_level=0.04,
                                    dark_dropout=0.5, edge_px=2, edge_dropout=0.5, flying=0.3, dropout=0.01),
    # in the spirit of a Kinect v2 / Azure Kinect: a few millimetres plus 0.2 % of the range, strong flying pixels
    "time_of_flight": DepthSensor("time_of_flight", "tof", 0.25, 10.0, range_std_m=0.003, range_std_per_m=0.002,
                                  grazing_deg=80.0, dark_level=0.03, dark_dropout=0.7, edge_px=1, edge_dropout=0.2,
                                  flying=0.6, dropout=0.005),
    # in the spirit of a RealSense D435: 5 cm baseline, sub-pixel stereo matching
    "active_stereo": DepthSensor("active_stereo", "disparity", 0.3, 10.0, baseline_m=0.05, disparity_std_px=0.08,
                                 disparity_step_px=1 / 32, grazing_deg=70.0, dark_level=0.02, dark_dropout=0.3,
                                 edge_px=2, edge_dropout=0.6, flying=0.2, dropout=0.02),
})


def sensor(name: str, **overrides) -> DepthSensor:
    """A preset by name, with fields replaced by ``overrides``."""
    return replace(PRESETS[name], **overrides)


def from_config(cfg) -> DepthSensor | None:
    """The sensor of a ``camera.depth_sensor`` config (None for ``ideal``): its preset with the keys it sets."""
    if cfg.model == "ideal":
        return None
    return sensor(cfg.model, **{k: v for k, v in cfg.model_dump().items() if k != "model" and v is not None})




def sense(model: DepthSensor, depth: np.ndarray, K: np.ndarray, rng: np.random.Generator,
          rgb: np.ndarray | None = None) -> np.ndarray:
    """The depth ``model`` reports for ideal z-depth ``depth`` (rows, cols)
    float32 metres, 0 = none; ``K`` the depth grid's (3, 3); ``rgb`` (rows,
    cols, 3) uint8 or None. Returns float32 metres, 0 = no return; finite.

    Float32 throughout (the depth is float32; the noise is centimetres). A
    pixel's draws are independent of every other's, and each rule draws only
    for the pixels it can change, in this order (from ``rng``): the
    range noise of the hits within range, the dark-surface loss of the dark
    ones still kept (with RGB), the dropout of those still kept, the edge draw
    of the edge pixels (lost or flying) and the flying pixels' mix."""
    z = np.asarray(depth, dtype=np.float32)
    if model.kind == "ideal":
        return z.copy()
    hit = (z > 0) & np.isfinite(z)
    seen = hit & (z >= model.min_range_m) & (z <= model.max_range_m)
    out = np.zeros(z.shape, np.float32)
    out[seen] = _noisy(model, z[seen], K[0, 0], rng)
    seen &= out > 0
    keep = seen & _facing(z, K, np.cos(np.radians(model.grazing_deg)))
    if rgb is not None and model.dark_dropout > 0:
        dark = np.add.reduce(rgb, axis=2, dtype=np.uint16) < 3 * 255.0 * model.dark_level  # mean of R, G, B
        _lose(keep, keep & dark, model.dark_dropout, rng)
    _lose(keep, keep, model.dropout, rng)
    edge = _edges(z, hit, model.edge_jump, model.edge_px) & seen
    u = _uniform(rng, int(np.count_nonzero(edge)))  # an edge pixel is lost, flies or stays
    lost, flies = u < model.edge_dropout, (u >= model.edge_dropout) & (u < model.edge_dropout + model.flying)
    keep[edge] &= ~lost
    if flies.any():
        # a flying pixel mixes the two sides of an edge, whatever the normal there (a depth map's is meaningless)
        fly = np.zeros(z.shape, bool)
        fly[edge] = flies
        lo, hi = _sides(z, hit, fly)
        out[fly] = lo + _uniform(rng, len(lo)) * (hi - lo)  # fly pixels are hits: both bounds are finite there
        keep |= fly
    keep &= np.isfinite(out)
    return np.where(keep, out, np.float32(0.0))


def _uniform(rng: np.random.Generator, shape) -> np.ndarray:
    return rng.random(shape, dtype=np.float32)


def _lose(keep: np.ndarray, where: np.ndarray, p: float, rng: np.random.Generator) -> None:
    """Drop each pixel of ``where`` from ``keep`` (in place) independently with probability ``p``.
    A rare loss (p < 5 %) draws how many (binomial) and then which (a uniform subset, without replacement):
    the same law as one draw per pixel, for a fraction of the draws."""
    if p <= 0:
        return
    if p >= 0.05:
        keep[where] = _uniform(rng, int(np.count_nonzero(where))) >= p
        return
    idx = np.flatnonzero(where)
    np.put(keep, idx[rng.choice(len(idx), rng.binomial(len(idx), p), replace=False)], False)


def _sides(z: np.ndarray, hit: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nearest and farthest hit among each pixel of ``at``'s 3×3 neighbours and itself (a grey erosion and
    dilation of the hits, at those pixels only)."""
    r, c = np.nonzero(at)
    lo, hi = np.full(len(r), np.inf, np.float32), np.zeros(len(r), np.float32)
    rows, cols = z.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            rr, cc = r + dr, c + dc
            inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
            rr, cc = np.clip(rr, 0, rows - 1), np.clip(cc, 0, cols - 1)
            v, on = z[rr, cc], hit[rr, cc] & inside
            np.minimum(lo, np.where(on, v, np.float32(np.inf)), out=lo)
            np.maximum(hi, np.where(on, v, np.float32(0.0)), out=hi)
    return lo, hi


def _noisy(model: DepthSensor, z: np.ndarray, focal_px: float, rng: np.random.Generator) -> np.ndarray:
    """Range noise of the model's kind on float32 z-depths (hits), float32; 0 where the disparity is ≤ 0."""
    n = rng.standard_normal(z.shape, dtype=np.float32)
    if model.kind == "tof":
        _tof_noise(n, z, np.float32(model.range_std_per_m), np.float32(model.range_std_m))
    else:
        step = model.disparity_step_px
        _disparity_noise(n, z, np.float32(focal_px * model.baseline_m), np.float32(model.disparity_std_px),
                         np.float32(1.0 / step if step > 0 else 0.0), np.float32(step), step > 0)
    return n


@njit(parallel=True, **JIT)
def _tof_noise(n, z, per_m, std):
    """In place: n (float32 standard normals) → z + n · (per_m · z + std), float32 ops in that order."""
    for i in prange(n.shape[0]):
        n[i] = n[i] * (per_m * z[i] + std) + z[i]


@njit(parallel=True, **JIT)
def _disparity_noise(n, z, fb, std, inv_step, step, quantise):
    """In place: n (float32 standard normals) → the depth fb / d of the disparity d = n · std + fb / z,
    rounded (half to even) to multiples of ``step`` when ``quantise``; 0 where d ≤ 0. Float32 ops in that
    order."""
    for i in prange(n.shape[0]):
        d = n[i] * std + fb / z[i]
        if quantise:
            d = np.float32(np.rint(d * inv_step)) * step
        n[i] = fb / d if d > 0 else np.float32(0.0)


@functools.lru_cache(maxsize=8)
def _rays(shape: tuple[int, int], k: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The depth grid's ray table: (1, cols) x and (rows, 1) y of the z = 1 rays through the pixel centres,
    and (rows, cols) their squared length, float32."""
    rows, cols = shape
    fx, cx, fy, cy = k
    x = ((np.arange(cols) + 0.5 - cx) / fx).astype(np.float32)[None, :]
    y = ((np.arange(rows) + 0.5 - cy) / fy).astype(np.float32)[:, None]
    r2 = x * x + y * y + np.float32(1.0)
    for a in (x, y, r2):
        a.flags.writeable = False
    return x, y, r2


def _facing(z: np.ndarray, K: np.ndarray, cos_min: float) -> np.ndarray:
    """Whether the angle between each pixel's ray r and the surface normal n estimated from the depth map (the
    cross product of the back-projected points' gradients along the grid, as np.gradient gives them) is within
    arccos(``cos_min``): |n · r| ≥ cos_min · |n| |r|, with n ≠ 0.

    With p = (x z, y z, z) for the z = 1 ray r = (x, y, 1) (x a function of the column, y of the row), the
    gradients along the columns and the rows are (∂(xz), y ∂z, ∂z) and (x ∂'z, ∂'(yz), ∂'z). With
    A = ∂(xz) − x ∂z and B = ∂'(yz) − y ∂'z their cross product is n = (−∂z B, −∂'z A, AB + A y ∂'z + B x ∂z)
    and n · r = AB, tested squared (no square roots). The differences are np.gradient's times 2 inside
    (a[i + 1] − a[i − 1]) and times 1 at the two ends (one-sided): the test is homogeneous in each pixel's
    differences, so the factor never shows."""
    x, y, r2 = _rays(z.shape, (float(K[0, 0]), float(K[0, 2]), float(K[1, 1]), float(K[1, 2])))
    out = np.empty(z.shape, np.bool_)
    _facing_kernel(np.ascontiguousarray(z, dtype=np.float32), x[0], y[:, 0], r2, np.float32(cos_min * cos_min), out)
    return out


@njit(inline="always", **JIT)
def _ends(k, n):
    """The neighbours (lo, hi) of index k of n taken by a difference: k ± 1 inside, one-sided at the ends."""
    return max(k - 1, 0), min(k + 1, n - 1)


@njit(parallel=True, **JIT)
def _facing_kernel(z, x, y, r2, cos2, out):
    """:func:`_facing` per pixel, float32 ops in this order (a difference of one value is 0)."""
    rows, cols = z.shape
    for i in prange(rows):
        i0, i1 = _ends(i, rows)
        yi = y[i]
        for j in range(cols):
            j0, j1 = _ends(j, cols)
            gc = z[i, j1] - z[i, j0]
            gr = z[i1, j] - z[i0, j]
            p, q = x[j] * gc, yi * gr
            a = (x[j1] * z[i, j1] - x[j0] * z[i, j0]) - p
            b = (y[i1] * z[i1, j] - y[i0] * z[i0, j]) - q
            ab = a * b
            nz = ab + a * q
            nz = nz + b * p
            gc, gr = gc * b, gr * a
            nn = gc * gc
            nn = nn + gr * gr
            nn = nn + nz * nz
            out[i, j] = ab * ab >= (r2[i, j] * nn) * cos2 and nn > 0


def _edges(z: np.ndarray, hit: np.ndarray, jump: float, width: int) -> np.ndarray:
    """Pixels within ``width`` of a depth discontinuity (a jump over ``jump`` × z, or a hit beside a miss)."""
    e = np.empty(z.shape, np.uint8)
    _jumps(np.ascontiguousarray(z, dtype=np.float32), np.ascontiguousarray(hit), np.float32(jump), e)
    if width > 1:
        e = cv2.dilate(e, np.ones((2 * width - 1, 2 * width - 1), np.uint8))
    return e.view(bool) & hit


@njit(inline="always", **JIT)
def _jump(a, b, j):
    """Whether depths a, b (0: no hit) differ by more than ``j`` × the nearer one (float32)."""
    return abs(a - b) > j * max(min(a, b), np.float32(1e-6))


@njit(parallel=True, **JIT)
def _jumps(z, hit, j, e):
    """``e`` (uint8 0/1): the pixels on either side of a :func:`_jump` to the next row or column."""
    rows, cols = z.shape
    zero = np.float32(0.0)
    for i in prange(rows):
        for k in range(cols):
            c = z[i, k] if hit[i, k] else zero
            big = False
            for di, dk in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                r, q = i + di, k + dk
                if 0 <= r < rows and 0 <= q < cols:
                    big = big or _jump(c, z[r, q] if hit[r, q] else zero, j)
            e[i, k] = big
