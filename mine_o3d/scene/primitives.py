"""Parametric mesh primitives as numpy arrays (outward normals, UVs).

Each function builds the part in its own frame; place it with
``Mesh.transformed``. Triangles wind counter-clockwise seen from outside.
"""

from __future__ import annotations

import numpy as np

from ..core.geometry import cross3
from ..core.types import OBB, Mesh


def box(half: tuple[float, float, float], center=(0.0, 0.0, 0.0)) -> Mesh:
    """Axis-aligned box, 24 vertices (flat faces), centred at ``center``."""
    hx, hy, hz = half
    verts, tris, uvs = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_ax, v_ax = [a for a in range(3) if a != axis]
            if sign < 0:
                u_ax, v_ax = v_ax, u_ax
            quad = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis] = sign
                p[u_ax] = a
                p[v_ax] = b
                quad.append(p)
            base = len(verts)
            verts.extend(quad)
            uvs.extend([(0, 0), (1, 0), (1, 1), (0, 1)])
            tris.extend([(base, base + 1, base + 2), (base, base + 2, base + 3)])
    v = np.array(verts) * np.array([hx, hy, hz]) + np.asarray(center, dtype=np.float64)
    return Mesh(v, np.array(tris, dtype=np.int64), np.array(uvs, dtype=np.float64))


def box_obb(half, center=(0.0, 0.0, 0.0), pass_through: bool = False) -> OBB:
    return OBB(np.asarray(center, dtype=np.float64), np.eye(3), np.asarray(half, dtype=np.float64), pass_through)


def sweep(
    positions: np.ndarray,
    normals: np.ndarray,
    binormals: np.ndarray,
    profile: np.ndarray,
    *,
    closed: bool,
    caps: bool = False,
    u_scale: float = 1.0,
    v: np.ndarray | None = None,
    scale: np.ndarray | None = None,
) -> Mesh:
    """Sweep a 2-D profile along a path.

    positions, normals, binormals : (n, 3) float   path and the frame's in-plane axes
    profile : (k, 2) float   profile points as (normal, binormal) coordinates, in
        counter-clockwise order for an outward-facing closed tube
    closed : the profile is a closed loop (a tube) rather than a polyline
    caps : close the ends of a closed tube with fans
    v : (n,) float  texture coordinate along the path (defaults to arc length)
    scale : (n,) float  per-ring scale of the profile (a growing volute), default 1
    """
    n, k = len(positions), len(profile)
    sc = np.ones(n) if scale is None else np.asarray(scale, dtype=np.float64)
    py = profile[None, :, 0, None] * sc[:, None, None]
    pz = profile[None, :, 1, None] * sc[:, None, None]
    ring = positions[:, None, :] + py * normals[:, None, :] + pz * binormals[:, None, :]
    verts = ring.reshape(-1, 3)
    kk = k if closed else k - 1
    i = np.arange(n - 1)[:, None]
    j = np.arange(kk)[None, :]
    j1 = (j + 1) % k
    a = i * k + j
    b = i * k + j1
    c = (i + 1) * k + j1
    d = (i + 1) * k + j
    # (a, b, c) and (a, c, d): counter-clockwise seen from outside when the
    # profile runs counter-clockwise in the (normal, binormal) plane
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    if v is None:
        v = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
    prof_len = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(profile, axis=0), axis=1))])
    uvs = np.stack(np.broadcast_arrays(prof_len[None, :] / u_scale, v[:, None] / u_scale), -1).reshape(-1, 2)
    mesh = Mesh(verts, tris.astype(np.int64), uvs)
    if caps and closed:
        parts = [mesh]
        for end, flip in ((0, True), (n - 1, False)):
            ctr = positions[end][None, :]
            base = ring[end]
            idx = np.arange(k)
            if flip:
                t = np.stack([np.zeros(k, int), (idx + 1) % k + 1, idx + 1], -1)
            else:
                t = np.stack([np.zeros(k, int), idx + 1, (idx + 1) % k + 1], -1)
            parts.append(Mesh(np.vstack([ctr, base]), t.astype(np.int64), np.zeros((k + 1, 2))))
        mesh = Mesh.merge(parts)
    return mesh


def circle(radius: float, segments: int) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], -1)


def cylinder(radius: float, length: float, segments: int = 24, center=(0.0, 0.0, 0.0)) -> Mesh:
    """Capped cylinder along +z, centred at ``center``."""
    z = np.array([-length / 2, length / 2])
    pos = np.zeros((2, 3))
    pos[:, 2] = z
    pos += np.asarray(center, dtype=np.float64)
    nrm = np.tile([1.0, 0.0, 0.0], (2, 1))
    bin_ = np.tile([0.0, 1.0, 0.0], (2, 1))
    return sweep(pos, nrm, bin_, circle(radius, segments), closed=True, caps=True)


def cylinder_obb(radius: float, length: float, center=(0.0, 0.0, 0.0), pass_through: bool = False) -> OBB:
    return box_obb((radius, radius, length / 2), center, pass_through)


def torus(major: float, minor: float, segments: int = 32, tube_segments: int = 10) -> Mesh:
    """Torus in the xy-plane around +z."""
    a = np.linspace(0, 2 * np.pi, segments + 1)
    pos = np.stack([major * np.cos(a), major * np.sin(a), np.zeros_like(a)], -1)
    nrm = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1)
    bin_ = np.tile([0.0, 0.0, 1.0], (len(a), 1))
    return sweep(pos, nrm, bin_, circle(minor, tube_segments), closed=True)


def ellipsoid(radii: tuple[float, float, float], segments: int = 20, rings: int = 10) -> Mesh:
    """UV ellipsoid centred at the origin."""
    th = np.linspace(0, np.pi, rings + 1)
    ph = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3) * np.asarray(radii)
    i = np.arange(rings)[:, None]
    j = np.arange(segments)[None, :]
    j1 = (j + 1) % segments
    a, b, c, d = i * segments + j, i * segments + j1, (i + 1) * segments + j1, (i + 1) * segments + j
    tris = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3), np.stack([a, c, b], -1).reshape(-1, 3)])
    uv = np.stack(np.broadcast_arrays(p / (2 * np.pi), t / np.pi), -1).reshape(-1, 2)
    return Mesh(v, tris.astype(np.int64), uv)


def place(axis_z: np.ndarray, center: np.ndarray) -> np.ndarray:
    """4×4 transform taking +z to ``axis_z`` (unit) and the origin to ``center``."""
    z = np.asarray(axis_z, dtype=np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = cross3(helper, z)
    x /= np.linalg.norm(x)
    y = cross3(z, x)
    m = np.eye(4)
    m[:3, :3] = np.stack([x, y, z], -1)
    m[:3, 3] = center
    return m
