"""Candidates for objects made from asset files, one function per placement
rule (floor, wall, on_pipe, roof, free). The asset is already in metres, in
the object frame and anchored (mine_o3d.library.meshfile); here it is scaled by
a draw, given a box collider (its bounding box in the object frame, so a mesh
that is not watertight collides like any other) and moved into the tunnel.
"""

from __future__ import annotations

import numpy as np

from ..core.types import Mesh
from .primitives import box_obb


def _u(rng, r) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def scaled(rng, asset) -> tuple[Mesh, float]:
    """The asset's mesh scaled by its draw (``size`` range of the longest extent, times ``scale``)."""
    e = asset.entry
    extent = float(np.ptp(asset.mesh.vertices, axis=0).max())
    s = _u(rng, e.scale) * (_u(rng, e.size) / extent if e.size is not None else 1.0)
    return Mesh(asset.mesh.vertices * s, asset.mesh.triangles, asset.mesh.uvs), s


def roof_z(profile, y: np.ndarray) -> np.ndarray:
    """Height of the roof above lateral position ``y`` (profile coordinates)."""
    y = np.asarray(y, dtype=np.float64)
    if profile.shape != "arched":
        return np.full(y.shape, profile.height)
    r, zc = profile.arch_radius, profile.arch_centre_z
    return zc + np.sqrt(np.clip(r * r - y * y, 0, None))


def _frame(samples, s):
    pos, t, n, b = (a[0] for a in samples.frame_at(np.array([s])))
    return pos, t, n, b


def _pose(rot: np.ndarray, at: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, at
    return m


def asset_candidate(rng, entry, asset, samples, profile, station, side_of, host_pipe):
    """(mesh, obbs, params, ignore) of one drawn position of ``asset``, or the name of the rule it failed.

    station: (lo, hi) metres; side_of(rng) → ±1; host_pipe(rng) → a PipeRun or None (on_pipe)."""
    mesh, s = scaled(rng, asset)
    lo_v, hi_v = mesh.vertices.min(0), mesh.vertices.max(0)
    obb = box_obb((hi_v - lo_v) / 2, (hi_v + lo_v) / 2)
    rule, pl = asset.entry.placement, entry.placement
    params = {"asset": asset.name, "file": asset.file, "scale": s, "roughness": asset.entry.roughness,
              "metallic": asset.entry.metallic,
              "size_m": [float(x) for x in hi_v - lo_v]}
    params.update({k: v for k, v in asset.report.items() if k.startswith("decimat")})
    ignore: tuple[int, ...] = ()
    if rule == "on_pipe":
        host = host_pipe(rng)
        if host is None:
            return "a pipe of the chosen side to sit on"
        lo, hi = max(station[0], host.s0 + 0.5), min(station[1], host.s1 - 0.5)
        if hi <= lo:
            return "station range outside every host pipe"
        st = float(rng.uniform(lo, hi))
        k = int(round((st - host.s0) / (host.s1 - host.s0) * (len(host.positions) - 1)))
        _, _, n, b = _frame(samples, st)
        x = host.tangents[k]
        z = b - (b @ x) * x
        z /= np.linalg.norm(z)
        if np.cross(z, x) @ n * host.side > 0:  # the asset's +y (a lever, a gearbox) faces away from the wall
            x = -x
        m = _pose(np.stack([x, np.cross(z, x), z], -1), host.positions[k])
        ignore, params["host"] = (host.owner,), host.owner
    else:
        st = float(rng.uniform(*station))
        pos, t, n, b = _frame(samples, st)
        side = side_of(rng)
        rot = np.stack([t if side > 0 else -t, side * n, b], -1)
        if rule == "floor":
            y = profile.width / 2 - _u(rng, pl.wall_gap) - hi_v[1]
            m = _pose(rot, pos + side * y * n)
        elif rule == "wall":
            zc = _u(rng, pl.height)
            hw = float(np.min(profile.half_width(np.array([zc + lo_v[2], zc + hi_v[2]]))))
            m = _pose(rot, pos + side * (hw - _u(rng, pl.wall_gap)) * n + zc * b)
        elif rule == "roof":
            half_y = max(abs(lo_v[1]), abs(hi_v[1]))
            y = float(rng.uniform(-1, 1)) * max(profile.width / 2 - half_y - 0.3, 0.0)
            top = float(np.min(roof_z(profile, np.array([y - half_y, y, y + half_y]))))
            m = _pose(rot, pos + y * n + (top - _u(rng, pl.roof_gap if hasattr(pl, "roof_gap") else (0.1, 0.1))) * b)
        else:  # free: on the floor anywhere across the opening, any heading
            a = float(rng.uniform(0, 2 * np.pi))
            turn = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])
            y = float(rng.uniform(-1, 1)) * profile.width / 2
            m = _pose(rot @ turn, pos + y * n)
        params.update(station=st, side="left" if side > 0 else "right")
    return mesh.transformed(m), (obb.transformed(m),), params, ignore
