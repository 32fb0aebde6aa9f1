"""Unlabelled clutter: things in a real drive that look like the classes and
are none of them — rails on the floor, cables on hangers along a wall, a
ventilation duct under the roof, rock bolts with mesh panels, floor grates.

Each kind is one function drawing a candidate in tunnel coordinates: (mesh,
colliders, params, ignore_walkway), where mesh is a function that builds the
mesh: only the candidate that passes the tests is built (a draw is made
before any mesh, so deferring it changes nothing). Rails and grates lie flat
on the floor, so the walkway may pass over them; everything else keeps out of
it. Clutter is placed after the equipment, by the same tests (inside the
opening, clear of every solid), under the ``clutter`` class: its own instance
ids and meshes in the label maps, never a COCO instance, void in panoptic. A
run (rails, cables, duct) that finds no clear stretch of its drawn length
among the walls' equipment is tried shorter, ``RUN_SHRINKS`` times halved; its
params then say ``shortened_from``. The rings and pieces each kind builds count
against the object-parts budget (``mine_o3d.config.checks.clutter_parts``).
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from ..core.geometry import cross3, readonly
from ..core.types import OBB, Mesh
from .colliders import WALKWAY
from .placement import inside_tunnel
from .primitives import box, box_obb, circle, cylinder, place, sweep

RECT = readonly([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
UNIT_BOX = box((1.0, 1.0, 1.0))


def boxes(half: np.ndarray, center: np.ndarray) -> Mesh:
    """Many axis-aligned boxes in one mesh: the vertices of :func:`box` for each row.

    half, center : (n, 3) float   half sizes and centres
    """
    half, center = np.asarray(half, dtype=np.float64), np.asarray(center, dtype=np.float64)
    n, k = len(half), len(UNIT_BOX.vertices)
    verts = UNIT_BOX.vertices[None] * half[:, None] + center[:, None]
    tris = UNIT_BOX.triangles[None] + k * np.arange(n)[:, None, None]
    return Mesh(verts.reshape(-1, 3), tris.reshape(-1, 3), np.tile(UNIT_BOX.uvs, (n, 1)))


def _u(rng, r) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _span(rng, entry, samples, length: float) -> tuple[float, float] | None:
    lo, hi = (0.0, samples.length) if entry.station is None else (max(0.0, entry.station[0]),
                                                                   min(samples.length, entry.station[1]))
    length = min(length, hi - lo)
    if length < 1.0:
        return None
    s0 = float(rng.uniform(lo, hi - length)) if hi - length > lo else lo
    return s0, s0 + length


def _run(samples, span, y: float, z: float, step: float = 0.5):
    """Stations, path, and the sweep's normal/binormal along a run at profile (y, z)."""
    st = np.unique(np.concatenate([np.arange(span[0], span[1], step), [span[1]]]))
    pos, t, n, b = samples.frame_at(st)
    return st, pos + y * n[:, :] + z * b, t, n, b


def _chunks(path: np.ndarray, t: np.ndarray, n: np.ndarray, half_yz: tuple[float, float], every: int = 2):
    """Box colliders along a run, one per ``every`` path steps, covering the chord's sag."""
    out = []
    idx = np.unique(np.concatenate([np.arange(0, len(path), every), [len(path) - 1]]))
    for i0, i1 in zip(idx[:-1], idx[1:]):
        c = (path[i0] + path[i1]) / 2
        ax = path[i1] - path[i0]
        half = np.linalg.norm(ax) / 2
        x = ax / max(2 * half, 1e-12)
        y = n[i0] - (n[i0] @ x) * x
        y /= np.linalg.norm(y)
        out.append(OBB(c, np.stack([x, y, cross3(x, y)], -1), np.array([half + 0.02, half_yz[0] + 0.02,
                                                                              half_yz[1] + 0.02])))
    return out


def rails(rng, entry, samples, profile):
    """A pair of rails on sleepers, along the floor."""
    span = _span(rng, entry, samples, _u(rng, entry.length))
    if span is None:
        return "station range shorter than 1 m"
    gauge, y = _u(rng, (0.6, 0.9)), float(rng.uniform(-0.25, 0.25)) * profile.width
    runs = [_run(samples, span, y + side * gauge, 0.13) for side in (-0.5, 0.5)]
    obbs = [o for st, path, t, n, b in runs for o in _chunks(path, t, n, (0.035, 0.06), every=4)]

    def mesh() -> Mesh:
        parts = [sweep(path, n, b, RECT * [0.07, 0.12], closed=True, caps=True) for st, path, t, n, b in runs]
        sleeper = box((0.1, gauge / 2 + 0.2, 0.035))
        parts += [sleeper.transformed(m) for m in _frames(*_run(samples, span, y, 0.035, 0.7))]
        return Mesh.merge(parts)

    return mesh, tuple(obbs), {"kind": "rails", "gauge": gauge, "from": span[0], "to": span[1]}, True


def cables(rng, entry, samples, profile):
    """Two to four cables along a wall on J-hangers into the rock."""
    span = _span(rng, entry, samples, _u(rng, entry.length))
    if span is None:
        return "station range shorter than 1 m"
    side = 1 if entry.side == "left" or (entry.side == "either" and rng.random() < 0.5) else -1
    z0 = _u(rng, (1.2, 2.4))
    hw = float(profile.half_width(np.array(z0 + 0.3)))
    k = int(rng.integers(2, 5))
    radii = [_u(rng, (0.012, 0.03)) for _ in range(k)]
    st, path, t, n, b = _run(samples, span, side * (hw - 0.12), z0 + 0.035 * (k - 1))
    obbs = _chunks(path, t, n, (0.04, 0.035 * k + 0.03), every=4)
    hangers = _frames(*_run(samples, span, side * (hw - 0.06), z0 + 0.035 * (k - 1), 1.5))
    obbs += [box_obb((0.015, 0.1, 0.04 * k + 0.05), pass_through=True).transformed(m) for m in hangers]

    def mesh() -> Mesh:
        parts = []
        for j, r in enumerate(radii):
            st, path, t, n, b = _run(samples, span, side * (hw - 0.12), z0 + 0.07 * j)
            parts.append(sweep(path, n, b, circle(r, 10), closed=True, caps=True))
        parts += [box((0.015, 0.09, 0.04 * k + 0.05)).transformed(m) for m in hangers]
        return Mesh.merge(parts)

    return mesh, tuple(obbs), {"kind": "cables", "cables": k, "from": span[0], "to": span[1],
                               "side": "left" if side > 0 else "right"}, False


def _frames(st, path, t, n, b) -> list[np.ndarray]:
    """4×4 transforms (x along the run, y, z its normal and binormal) at each station of a run."""
    out = []
    for i in range(len(st)):
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = np.stack([t[i], n[i], b[i]], -1), path[i]
        out.append(m)
    return out


def duct(rng, entry, samples, profile):
    """A ventilation duct under the roof on straps."""
    span = _span(rng, entry, samples, _u(rng, entry.length))
    if span is None:
        return "station range shorter than 1 m"
    r = _u(rng, (0.25, 0.45))
    y = float(rng.uniform(-1, 1)) * max(profile.width / 2 - r - 0.6, 0.0)
    top = float(np.min(_roof(profile, np.array([y - r, y, y + r]))))
    z = top - r - 0.15
    st, path, t, n, b = _run(samples, span, y, z)
    obbs = _chunks(path, t, n, (r, r), every=2)
    straps = _frames(*_run(samples, span, y, z + r + 0.08, 2.0))
    obbs += [box_obb((0.02, 0.02, 0.12), pass_through=True).transformed(m) for m in straps]

    def mesh() -> Mesh:
        parts = [sweep(path, n, b, circle(r, 24), closed=True, caps=True)]
        return Mesh.merge(parts + [box((0.02, 0.02, 0.12)).transformed(m) for m in straps])

    return mesh, tuple(obbs), {"kind": "duct", "diameter": 2 * r, "from": span[0], "to": span[1]}, False


def _roof(profile, y):
    from .placed_assets import roof_z

    return roof_z(profile, y)


def rock_bolts(rng, entry, samples, profile):
    """A welded-mesh panel on a wall held by a grid of rock bolts (plates and nuts)."""
    span = _span(rng, entry, samples, _u(rng, (2.0, 3.0)))
    if span is None:
        return "station range shorter than 1 m"
    side = 1 if entry.side == "left" or (entry.side == "either" and rng.random() < 0.5) else -1
    wall_top = profile.wall_height if profile.shape == "arched" else profile.height
    z0, z1 = 0.9, min(wall_top - 0.1, 2.9)
    if z1 - z0 < 0.5:
        return "a wall tall enough for a panel"
    s = (span[0] + span[1]) / 2
    pos, t, n, b = (a[0] for a in samples.frame_at(np.array([s])))
    hw = profile.width / 2
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = np.stack([t, side * n, b], -1), pos + side * (hw - 0.03) * n + (z0 + z1) / 2 * b
    half_l, half_h = (span[1] - span[0]) / 2, (z1 - z0) / 2
    obbs = (box_obb((half_l, 0.03, half_h), (0, -0.03, 0), pass_through=True).transformed(m),)

    def mesh() -> Mesh:
        parts = [_wire_mesh(half_l, half_h, 0.15, 0.45)]
        for x in np.arange(-half_l + 0.25, half_l, 1.0):
            for z in np.arange(-half_h + 0.25, half_h, 1.0):
                parts.append(box((0.075, 0.006, 0.075), (x, -0.01, z)))
                nut = place(np.array([0.0, -1.0, 0.0]), np.array([x, -0.04, z]))
                parts.append(cylinder(0.02, 0.05, 8).transformed(nut))
        return Mesh.merge(parts).transformed(m)

    return mesh, obbs, {"kind": "rock_bolts", "station": s, "side": "left" if side > 0 else "right"}, False


def _wire_mesh(half_l: float, half_h: float, pitch: float, piece: float) -> Mesh:
    """A welded-wire panel in the plane y = 0: wires every ``pitch`` metres, each cut into pieces of about
    ``piece`` metres, so that the raycaster's BVH holds small boxes instead of long overlapping ones."""
    halves, centres = [], []
    for along, across, half_a, half_b in ((0, 2, half_l, half_h), (2, 0, half_h, half_l)):
        n = max(1, int(np.ceil(2 * half_b / piece)))
        a = np.arange(-half_a, half_a + 1e-9, pitch)
        k = np.arange(n)
        lo, hi = -half_b + 2 * half_b * k / n, -half_b + 2 * half_b * (k + 1) / n  # (n,): the pieces of a wire
        half, c = np.full((len(a), n, 3), 0.003), np.zeros((len(a), n, 3))
        half[..., across], c[..., across], c[..., along] = (hi - lo) / 2, (hi + lo) / 2, a[:, None]
        halves.append(half.reshape(-1, 3))
        centres.append(c.reshape(-1, 3))
    return boxes(np.concatenate(halves), np.concatenate(centres))


def grate(rng, entry, samples, profile):
    """A floor grate: a frame with bearing bars, flat on the floor."""
    lo, hi = (0.0, samples.length) if entry.station is None else (max(0.0, entry.station[0]),
                                                                   min(samples.length, entry.station[1]))
    if hi - lo < 1.0:
        return "station range shorter than 1 m"
    s = float(rng.uniform(lo + 0.5, hi - 0.5))
    w, d = _u(rng, (0.8, 1.4)), _u(rng, (0.5, 0.9))
    y = float(rng.uniform(-1, 1)) * (profile.width / 2 - d / 2 - 0.2)
    pos, t, n, b = (a[0] for a in samples.frame_at(np.array([s])))
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = np.stack([t, n, b], -1), pos + y * n + 0.02 * b
    obbs = (box_obb((w / 2 + 0.02, d / 2 + 0.02, 0.02)).transformed(m),)

    def mesh() -> Mesh:
        parts = [box((w / 2, 0.02, 0.02), (0, sgn * d / 2, 0)) for sgn in (-1, 1)]
        parts += [box((0.02, d / 2, 0.02), (sgn * w / 2, 0, 0)) for sgn in (-1, 1)]
        parts += [box((0.004, d / 2, 0.018), (x, 0, 0)) for x in np.arange(-w / 2 + 0.04, w / 2 - 0.02, 0.035)]
        return Mesh.merge(parts).transformed(m)

    return mesh, obbs, {"kind": "grate", "station": s, "size": [w, d]}, True


RUNS = frozenset({"rails", "cables", "duct"})  # kinds drawn as runs of ClutterEntry.length
RUN_SHRINKS = 3  # a run with no clear stretch of its length is tried at ½, ¼ and ⅛ of it before placement fails
KINDS = MappingProxyType({"rails": rails, "cables": cables, "duct": duct, "rock_bolts": rock_bolts, "grate": grate})


def place_clutter(cfg, variation: int, samples, profile, colliders, first_id: int, rng_for, stream: int) -> list:
    """Every clutter piece of ``cfg.clutter`` (entries with count 0 cost nothing), ids from ``first_id``."""
    from ..core.classes import CLUTTER
    from ..core.errors import PlacementError
    from ..core.types import SceneObject

    out, next_id = [], first_id
    for i, entry in enumerate(cfg.clutter):
        for k in range(entry.count):
            rng = rng_for(cfg.seed, variation, stream, i, k)
            c, drawn = None, entry
            for shrink in range(RUN_SHRINKS + 1 if entry.kind in RUNS else 1):
                if shrink:  # no clear run of the asked length: half as long, the same rules
                    drawn = entry.model_copy(update={"length": [v * 0.5**shrink for v in entry.length]})
                c = _first_clear(rng, drawn, samples, profile, colliders)
                if c is not None:
                    break
            if c is None:
                shorter = (f" (runs down to {entry.length[0] * 0.5**RUN_SHRINKS:g} m included)"
                           if entry.kind in RUNS else "")
                raise PlacementError(f"clutter[{i}] #{k + 1}: could not place {entry.kind} in {entry.max_tries} "
                                     f"tries clear of the equipment{shorter}; lower count or widen station")
            build_mesh, obbs, params, _ = c
            if drawn is not entry:
                params = dict(params, shortened_from=list(entry.length))
            colliders.add(obbs, next_id, f"{CLUTTER}#{next_id}")
            out.append(SceneObject(next_id, CLUTTER, f"{CLUTTER}_{entry.kind}_{k + 1:03d}", build_mesh(), obbs,
                                   dict(params, clutter_entry=i)))
            next_id += 1
    return out


def _first_clear(rng, entry, samples, profile, colliders):
    """The first of ``entry.max_tries`` candidates inside the opening and clear of every solid, or None."""
    for _ in range(entry.max_tries):
        c = KINDS[entry.kind](rng, entry, samples, profile)
        if isinstance(c, str) or not inside_tunnel(c[1], samples, profile):
            continue
        if colliders.first_hit(c[1], entry.clearance, (WALKWAY,) if c[3] else ()) is None:
            return c
    return None
