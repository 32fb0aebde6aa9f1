"""Tunnel cross-section profiles and the swept tunnel surfaces.

Profile coordinates are ``(y, z)``: y to the walker's left (along the
centreline frame's N), z up (along B), with the floor centre at (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import GeometryError
from ..core.geometry import FrameSamples
from ..core.types import Mesh
from .primitives import sweep

# Widest floor strip, metres. A floor swept from one straight line is a row of triangles as wide as the
# tunnel whose bounding boxes, on bends and ramps, each cover metres of floor: every ray that reaches the
# floor near rails, grates or equipment footings then tests them all. The same plane cut into narrow strips
# keeps the boxes local (bench/assets.py measures the bundled walk with and without its clutter).
FLOOR_STRIP_M = 1.0


@dataclass(frozen=True)
class Profile:
    shape: str
    width: float
    height: float
    wall_height: float  # springline for arched; = height for rectangular
    segments: int

    @property
    def arch_radius(self) -> float:
        rise, half = self.height - self.wall_height, self.width / 2
        return (half * half + rise * rise) / (2 * rise) if rise > 0 else np.inf

    @property
    def arch_centre_z(self) -> float:
        return self.height - self.arch_radius

    def half_width(self, z: np.ndarray) -> np.ndarray:
        """Half-width of the opening at height z (0 outside [0, height])."""
        z = np.asarray(z, dtype=np.float64)
        hw = np.full(z.shape, self.width / 2)
        if self.shape == "arched":
            r, zc = self.arch_radius, self.arch_centre_z
            in_arch = z > self.wall_height
            hw = np.where(in_arch, np.sqrt(np.clip(r * r - (z - zc) ** 2, 0, None)), hw)
        return np.where((z < 0) | (z > self.height), 0.0, hw)

    def contains(self, y: np.ndarray, z: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """True where (y, z) lies inside the opening, at least ``margin`` from
        the walls and roof (the floor counts from z = 0 with the same margin)."""
        y, z = np.asarray(y), np.asarray(z)
        # the opening narrows upward only, so the margin is taken at z + margin
        hw = self.half_width(np.clip(z + max(margin, 0.0), 0.0, self.height)) - margin
        return (z >= margin) & (z <= self.height - margin) & (np.abs(y) <= hw)

    def pieces(self) -> dict[str, np.ndarray]:
        """Polylines of the surfaces, ordered clockwise around the opening in
        the (y, z) plane so that swept faces point into the tunnel."""
        hw, wh, h = self.width / 2, self.wall_height, self.height
        strips = max(1, int(np.ceil(self.width / FLOOR_STRIP_M)))
        floor = np.stack([np.linspace(hw, -hw, strips + 1), np.zeros(strips + 1)], -1)
        right = np.array([[-hw, 0.0], [-hw, wh]])
        left = np.array([[hw, wh], [hw, 0.0]])
        if self.shape == "arched":
            r, zc = self.arch_radius, self.arch_centre_z
            a0 = np.arctan2(wh - zc, -hw)
            a1 = np.arctan2(wh - zc, hw)
            a = np.linspace(a0, a1, self.segments + 1)  # clockwise: from the right springline over the crown
            roof = np.stack([r * np.cos(a), zc + r * np.sin(a)], -1)
            roof[0], roof[-1] = [-hw, wh], [hw, wh]
        else:
            roof = np.array([[-hw, h], [hw, h]])
            right = np.array([[-hw, 0.0], [-hw, h]])
            left = np.array([[hw, h], [hw, 0.0]])
        return {"floor": floor, "wall": (right, left), "roof": roof}

    def max_radius(self) -> float:
        hw = self.width / 2
        return float(np.hypot(hw, self.height))


def profile_from_config(cfg) -> Profile:  # cfg: config.ProfileConfig
    if cfg.shape == "arched":
        wh = cfg.wall_height if cfg.wall_height is not None else 0.65 * cfg.height
    else:
        wh = cfg.height
    return Profile(cfg.shape, cfg.width, cfg.height, wh, cfg.segments)


def sweep_rate(samples: FrameSamples, profile: Profile):
    """How fast each profile corner moves per metre of station, (n, 4), with
    the curvature components κ·N, κ·B (n,) and the corners (4, 2).

    A ring point (y, z) moves at rate 1 − (y κ·N + z κ·B); where that reaches
    zero the walls self-intersect.
    """
    kn = np.sum(samples.curvature * samples.normal, axis=1)
    kb = np.sum(samples.curvature * samples.binormal, axis=1)
    hw, h = profile.width / 2, profile.height
    corners = np.array([[hw, 0.0], [-hw, 0.0], [hw, h], [-hw, h]])
    rate = 1.0 - (corners[None, :, 0] * kn[:, None] + corners[None, :, 1] * kb[:, None])
    return rate, kn, kb, corners


def check_bends(samples: FrameSamples, profile: Profile, centreline, key: str = "tunnel.centreline") -> None:
    """Raise if the sweep would fold over itself (a bend tighter than the profile)."""
    rate, kn, kb, corners = sweep_rate(samples, profile)
    worst = int(np.argmin(rate.min(axis=1)))
    if rate.min() <= 0.05:
        kappa = float(np.hypot(kn[worst], kb[worst]))
        # the sweep folds where radius < (offset of a profile corner toward the bend centre) / 0.95
        reach = float(np.max(corners[:, 0] * kn[worst] + corners[:, 1] * kb[worst])) / max(kappa, 1e-12)
        cp = centreline.control_point_near(samples.s[worst])
        raise GeometryError(
            f"{key}[{cp}]: the bend near station {samples.s[worst]:.1f} m has radius "
            f"{1 / max(kappa, 1e-12):.2f} m, tighter than this profile allows "
            f"(≥ {reach / 0.95:.2f} m for width {profile.width} m, height {profile.height} m); "
            "move the control points apart or soften the turn"
        )


def tunnel_meshes(samples: FrameSamples, profile: Profile, texture_scale_m: float) -> dict[str, Mesh]:
    """Swept floor, wall and roof meshes in world coordinates."""
    out = {}
    for name, poly in profile.pieces().items():
        polys = poly if isinstance(poly, tuple) else (poly,)
        parts = [
            sweep(
                samples.position,
                samples.normal,
                samples.binormal,
                p,
                closed=False,
                u_scale=texture_scale_m,
                v=samples.s,
            )
            for p in polys
        ]
        out[name] = Mesh.merge(parts)
    return out
