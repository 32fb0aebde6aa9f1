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

from dataclasses import dataclass, replace
from types import MappingProxyType

import cv2
import numpy as np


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
    cols, 3) uint8 or None. Returns float32 metres, 0 = no return; finite."""
    z = np.asarray(depth, dtype=np.float64)
    if model.kind == "ideal":
        return z.astype(np.float32)
    hit = (z > 0) & np.isfinite(z)
    out = _noisy(model, np.where(hit, z, 1.0), K[0, 0], rng)
    seen = hit & (z >= model.min_range_m) & (z <= model.max_range_m) & (out > 0)
    keep = seen & (_facing(z, K) >= np.cos(np.radians(model.grazing_deg)))
    if rgb is not None and model.dark_dropout > 0:
        dark = rgb.mean(axis=2) < 255.0 * model.dark_level
        keep &= ~(dark & (rng.random(z.shape) < model.dark_dropout))
    keep &= rng.random(z.shape) >= model.dropout
    edge = _edges(z, hit, model.edge_jump, model.edge_px)
    u = rng.random(z.shape)
    keep &= ~(edge & (u < model.edge_dropout))
    # a flying pixel mixes the two sides of an edge, whatever the normal there (a depth map's is meaningless)
    fly = edge & (u >= model.edge_dropout) & (u < model.edge_dropout + model.flying) & seen
    if fly.any():
        lo = cv2.erode(np.where(hit, z, np.inf).astype(np.float32), np.ones((3, 3), np.uint8))
        hi = cv2.dilate(np.where(hit, z, 0.0).astype(np.float32), np.ones((3, 3), np.uint8))
        t = rng.random(z.shape)
        out = out.copy()
        out[fly] = lo[fly] + t[fly] * (hi[fly] - lo[fly])  # fly pixels are hits: both bounds are finite there
        keep |= fly
    out = np.where(keep & np.isfinite(out), out, 0.0)
    return out.astype(np.float32)


def _noisy(model: DepthSensor, z: np.ndarray, focal_px: float, rng: np.random.Generator) -> np.ndarray:
    """Range noise of the model's kind on a (rows, cols) z-depth without misses."""
    n = rng.standard_normal(z.shape)
    if model.kind == "tof":
        return z + (model.range_std_m + model.range_std_per_m * z) * n
    fb = focal_px * model.baseline_m
    d = fb / z + model.disparity_std_px * n
    if model.disparity_step_px > 0:
        d = np.round(d / model.disparity_step_px) * model.disparity_step_px
    return np.where(d > 0, fb / np.maximum(d, 1e-12), 0.0)


def _facing(z: np.ndarray, K: np.ndarray) -> np.ndarray:
    """|cos| of the angle between each pixel's ray and the surface normal estimated from the depth map."""
    rows, cols = np.indices(z.shape, dtype=np.float64)
    ray = np.stack([(cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1], np.ones_like(z)], -1)
    p = ray * z[..., None]
    du, dv = np.gradient(p, axis=1), np.gradient(p, axis=0)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1) * np.linalg.norm(ray, axis=-1)
    return np.abs(np.einsum("ijk,ijk->ij", n, ray)) / np.maximum(norm, 1e-300)


def _edges(z: np.ndarray, hit: np.ndarray, jump: float, width: int) -> np.ndarray:
    """Pixels within ``width`` of a depth discontinuity (a jump over ``jump`` × z, or a hit beside a miss)."""
    zz = np.where(hit, z, 0.0)
    e = np.zeros(z.shape, bool)
    for a, b, ea, eb in ((zz[:-1], zz[1:], e[:-1], e[1:]), (zz[:, :-1], zz[:, 1:], e[:, :-1], e[:, 1:])):
        big = np.abs(a - b) > jump * np.maximum(np.minimum(a, b), 1e-6)
        ea |= big  # views of e: both sides of the jump
        eb |= big
    if width > 1:
        e = cv2.dilate(e.astype(np.uint8), np.ones((2 * width - 1, 2 * width - 1), np.uint8)) > 0
    return e & hit
